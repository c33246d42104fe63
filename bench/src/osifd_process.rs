//! The real osifd process for the `jitter` benchmark (`--osifd`): the built `osifd` binary,
//! started as users start it, with a config file of `[rt]` overrides (a variant), a unique
//! service prefix and `--cycles N`. A client (osif-client, the lease held and renewed as the
//! CLI does) starts the default probe; when osifd leaves its loop after N cycles it writes the
//! RT loop's timing (`--timing-report`, `osif_rt::timing::TimingStats::report`), which this
//! reads back into the loop's own histograms.

use osif_client::{Client, LeaseKeeper};
use osif_msgs::TaskParamsV2;
use osif_rt::timing::TimingStats;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// How long osifd may take to open its services.
const START_TIMEOUT: Duration = Duration::from_secs(20);

/// One osifd configuration under test: a name and `[rt]` keys with their TOML values.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Variant {
    pub name: String,
    /// `(key, TOML value)` pairs written under `[rt]`.
    pub rt: Vec<(String, String)>,
}

impl Variant {
    /// `NAME` (osifd's defaults) or `NAME:KEY=VALUE,KEY=VALUE` (`[rt]` keys, TOML values,
    /// e.g. `spin:spin-us=60` or `iso:isolate-non-rt=true,cpu-dma-latency-us=0`).
    pub fn parse(spec: &str) -> Result<Self, String> {
        let (name, keys) = spec.split_once(':').unwrap_or((spec, ""));
        if name.is_empty() {
            return Err(format!("variant `{spec}`: empty name"));
        }
        let mut rt = Vec::new();
        for kv in keys.split(',').filter(|s| !s.is_empty()) {
            let (k, v) = kv
                .split_once('=')
                .ok_or_else(|| format!("variant `{spec}`: `{kv}` is not KEY=VALUE"))?;
            rt.push((k.trim().to_string(), v.trim().to_string()));
        }
        Ok(Self {
            name: name.to_string(),
            rt,
        })
    }

    /// `key = value` under `[rt]` unless the variant sets `key` itself.
    pub fn with_default(mut self, key: &str, value: &str) -> Self {
        if !self.rt.iter().any(|(k, _)| k == key) {
            self.rt.push((key.to_string(), value.to_string()));
        }
        self
    }

    /// The config file's text (every other key: osifd's default).
    pub fn config_toml(&self, scenario: Option<&Path>) -> String {
        let mut s = String::from("[rt]\n");
        for (k, v) in &self.rt {
            s.push_str(&format!("{k} = {v}\n"));
        }
        if let Some(p) = scenario {
            s.push_str(&format!(
                "[hal]\nscenario = {:?}\n",
                p.display().to_string()
            ));
        }
        s
    }

    /// `key=value,…` for reports (`defaults` when none).
    pub fn describe(&self) -> String {
        if self.rt.is_empty() {
            "defaults".into()
        } else {
            self.rt
                .iter()
                .map(|(k, v)| format!("{k}={v}"))
                .collect::<Vec<_>>()
                .join(",")
        }
    }
}

/// The osifd binary beside this benchmark's (`target/release/osifd` for a release build).
pub fn find_osifd() -> Option<PathBuf> {
    let exe = std::env::current_exe().ok()?;
    let p = exe.parent()?.join("osifd");
    p.is_file().then_some(p)
}

/// What one osifd process measured.
#[derive(Debug)]
pub struct ProcessRun {
    pub timing: TimingStats,
    /// Lease renewals the client got while the probe ran.
    pub renewals: u64,
    /// osifd's start (process spawn → the probe accepted), s.
    pub start_s: f64,
}

/// The default probe (osif-control's `TaskParams::probe()`, the paper's values), as sent.
fn probe_params() -> TaskParamsV2 {
    osif_daemon::svc::wire_params(&osif_control::task::TaskParams::probe())
}

/// Runs `exe` for `cycles` cycles with `variant`'s config on `prefix`; the probe is started as
/// soon as osifd answers. `keep_off` is the RT core: the client's thread (lease renewals) is
/// kept off it, so the harness does not run where it measures. Files go to `dir`.
pub fn run_osifd_process(
    exe: &Path,
    variant: &Variant,
    scenario: Option<&Path>,
    cycles: u64,
    prefix: &str,
    dir: &Path,
    keep_off: usize,
) -> Result<ProcessRun, String> {
    let tag = prefix.replace('/', "_");
    let config = dir.join(format!("{tag}osifd.toml"));
    let report = dir.join(format!("{tag}timing.txt"));
    let log = dir.join(format!("{tag}osifd.log"));
    std::fs::write(&config, variant.config_toml(scenario)).map_err(|e| e.to_string())?;
    let _ = std::fs::remove_file(&report);
    let log_file = std::fs::File::create(&log).map_err(|e| e.to_string())?;
    let t0 = Instant::now();
    let mut child = Command::new(exe)
        .arg("--config")
        .arg(&config)
        .args(["--prefix", prefix, "--cycles", &cycles.to_string()])
        .arg("--timing-report")
        .arg(&report)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(log_file)
        .spawn()
        .map_err(|e| format!("{}: {e}", exe.display()))?;
    let prefix_owned = prefix.to_string();
    // The client on its own thread, off the RT core; it returns when osifd is gone.
    let client = std::thread::spawn(move || -> Result<(u64, f64), String> {
        let _ = osif_rt::keep_off_core(keep_off);
        let deadline = Instant::now() + START_TIMEOUT;
        let mut c = loop {
            match Client::connect_with_prefix(&prefix_owned) {
                Ok(c) => break c,
                Err(_) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(20))
                }
                Err(e) => return Err(format!("osifd did not answer: {e}")),
            }
        };
        c.acquire_lease().map_err(|e| format!("lease: {e}"))?;
        let r = c
            .start_probe(probe_params())
            .map_err(|e| format!("probe: {e}"))?;
        if !r.accepted {
            return Err(format!("probe refused (reason {})", r.reason));
        }
        let started = t0.elapsed().as_secs_f64();
        let mut keeper = LeaseKeeper::new(LeaseKeeper::DEFAULT_PERIOD);
        // Renew until the daemon stops answering (it left its loop after its cycles).
        while keeper.tick(&mut c).is_ok() {
            std::thread::sleep(Duration::from_millis(10));
        }
        Ok((keeper.renewals(), started))
    });
    let status = child.wait().map_err(|e| e.to_string())?;
    let client = client.join().map_err(|_| "the client thread panicked")?;
    let log_text = std::fs::read_to_string(&log).unwrap_or_default();
    if !status.success() {
        return Err(format!("osifd exited with {status}:\n{log_text}"));
    }
    let (renewals, start_s) = client.map_err(|e| format!("{e}\nosifd's log:\n{log_text}"))?;
    let text = std::fs::read_to_string(&report)
        .map_err(|e| format!("{}: {e}\nosifd's log:\n{log_text}", report.display()))?;
    let timing = TimingStats::from_report(&text)?;
    for f in [&config, &report, &log] {
        let _ = std::fs::remove_file(f);
    }
    Ok(ProcessRun {
        timing,
        renewals,
        start_s,
    })
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn variants_are_read_from_their_spec() {
        let v = Variant::parse("base").unwrap();
        assert_eq!((v.name.as_str(), v.rt.len()), ("base", 0));
        assert_eq!(v.describe(), "defaults");
        let v = Variant::parse("iso:isolate-non-rt=true, spin-us=60").unwrap();
        assert_eq!(v.describe(), "isolate-non-rt=true,spin-us=60");
        assert_eq!(
            v.config_toml(Some(Path::new("s.toml"))),
            "[rt]\nisolate-non-rt = true\nspin-us = 60\n[hal]\nscenario = \"s.toml\"\n"
        );
        // The config osifd will read is a valid one.
        osif_daemon::config::DaemonConfig::from_toml_str(&v.config_toml(None), "v.toml").unwrap();
        // The harness's core goes in unless the variant names one.
        let v = Variant::parse("a:spin-us=0")
            .unwrap()
            .with_default("cpu", "1");
        assert_eq!(v.describe(), "spin-us=0,cpu=1");
        let v = Variant::parse("b:cpu=0").unwrap().with_default("cpu", "1");
        assert_eq!(v.describe(), "cpu=0");
        assert!(Variant::parse(":spin-us=1").is_err());
        assert!(Variant::parse("x:spin-us").is_err());
    }
}
