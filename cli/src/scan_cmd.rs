//! `osif probe --at` and `osif scan`: moves and probes in sequence on osifd, each one a task of
//! its own (`osif_client::run_task`), with the contact point of every probe from its state
//! samples (`osif_client::scan::contact_point`: the zero-force intercept of the loading).
//!
//! Each move and each probe takes the lease and gives it back (as `osif move` and `osif probe`
//! do), so a `stop` or another client's command between two points is honoured. A probe that
//! finds nothing within its travel is recorded as a point without contact and the scan goes
//! on; any other failure (fault, refusal, a lost daemon, Ctrl-C) ends the scan, and what was
//! scanned so far is still written.

use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;
use osif_client::scan::{
    ContactPoint, Grid, PlaneFit, ProbeSample, SCAN_CSV_HEADER, ScanPoint, contact_point,
    fit_plane, scan_csv_line,
};
use osif_client::{Client, Error, TaskRequest, TaskSummary, exit, run_task};
use osif_msgs::{
    DirectionFrame, MoveInterpolation, MoveParamsV1, MoveTarget, StateV3, TaskOutcomeCode,
    TaskParamsV2,
};

/// Most points a scan accepts (a 20 × 20 grid).
pub const MAX_SCAN_POINTS: usize = 400;

/// The task's approach direction in the base frame: as given, or the TCP's z axis now.
fn base_direction(params: &TaskParamsV2, state: &StateV3) -> Vector3<f64> {
    let d = Vector3::from(params.direction).normalize();
    match params.frame() {
        Some(DirectionFrame::Tool) => crate::payload_cmd::rotation(&state.o_q_tcp) * d,
        _ => d,
    }
}

/// Moves the TCP to `p` (base frame) keeping its orientation, at `speed` × the configured
/// limits.
fn move_to(client: &mut Client, p: [f64; 3], speed: f64) -> Result<TaskSummary, Error> {
    let mut m = MoveParamsV1::zeroed();
    m.target = MoveTarget::Position.as_u32();
    m.o_p = p;
    m.velocity_scale = speed;
    m.interpolation = MoveInterpolation::Auto.as_u32();
    run_task(client, &TaskRequest::moving(m, 30.0), |_, _| Ok(()))
}

/// What one probe gave.
struct Probed {
    outcome: Option<TaskOutcomeCode>,
    contact: Option<ContactPoint>,
    hold_force_n: f64,
}

/// One probe with `params` from where the arm is; a probe without contact is a result, not an
/// error.
fn probe_once(client: &mut Client, params: TaskParamsV2) -> Result<Probed, Error> {
    let mut samples: Vec<ProbeSample> = Vec::new();
    let (mut hold_sum, mut hold_n) = (0.0, 0u32);
    let hold = osif_msgs::TaskPhaseCode::Hold.as_u32();
    let result = run_task(client, &TaskRequest::probe(params), |s, p| {
        if p.started {
            samples.push(ProbeSample::of(s));
            if s.task_phase == hold {
                hold_sum += s.f_hat;
                hold_n += 1;
            }
        }
        Ok(())
    });
    let hold_force_n = if hold_n > 0 {
        hold_sum / f64::from(hold_n)
    } else {
        f64::NAN
    };
    match result {
        Ok(summary) => Ok(Probed {
            outcome: summary.outcome,
            contact: contact_point(&samples, params.f_ref),
            hold_force_n,
        }),
        Err(Error::Aborted { outcome, .. }) if outcome == TaskOutcomeCode::NoContact => {
            Ok(Probed {
                outcome: Some(outcome),
                contact: None,
                hold_force_n,
            })
        }
        Err(e) => Err(e),
    }
}

fn fmt_point(p: &[f64; 3]) -> String {
    format!("({:.4}, {:.4}, {:.4})", p[0], p[1], p[2])
}

/// `osif probe --at X,Y,Z`: moves to `standoff` before the point along the task direction,
/// probes, and reports the contact point (the probe retracts to where it started).
pub fn probe_at(
    client: &mut Client,
    params: TaskParamsV2,
    at: [f64; 3],
    standoff: f64,
    speed: f64,
) -> Result<i32, Error> {
    if !(standoff.is_finite() && standoff > 0.0 && standoff < params.max_travel_m) {
        eprintln!(
            "--standoff {standoff} must be > 0 and below --max-travel {}",
            params.max_travel_m
        );
        return Ok(exit::USAGE);
    }
    let (_, state) = client.snapshot()?;
    let d = base_direction(&params, &state);
    let start = Vector3::from(at) - d * standoff;
    println!(
        "moving to {} ({standoff} m before the point)",
        fmt_point(&start.into())
    );
    move_to(client, start.into(), speed)?;
    // The move kept the orientation: a tool direction is the same vector in the base frame now.
    let params = TaskParamsV2 {
        direction: d.into(),
        direction_frame: DirectionFrame::Base.as_u32(),
        ..params
    };
    let r = probe_once(client, params)?;
    match r.contact {
        Some(c) => {
            let off = Vector3::from(c.p) - Vector3::from(at);
            println!(
                "contact at {} m: {:+.2} mm from the point along the direction ({} , {} samples{})",
                fmt_point(&c.p),
                off.dot(&d) * 1e3,
                method_name(&c),
                c.samples,
                c.stiffness_n_per_m
                    .map_or_else(String::new, |k| format!(", surface {k:.0} N/m"))
            );
            Ok(exit::OK)
        }
        None => {
            println!(
                "no contact point ({})",
                r.outcome.map_or("no outcome", |o| o.as_str())
            );
            Ok(exit::for_outcome(
                r.outcome.unwrap_or(TaskOutcomeCode::NoContact),
            ))
        }
    }
}

fn method_name(c: &ContactPoint) -> &'static str {
    match c.method {
        osif_client::scan::ContactMethod::LoadingIntercept => "loading intercept",
        osif_client::scan::ContactMethod::LatchedZc => "latched z_c",
    }
}

/// `osif scan`: probes every grid point from its start position (moving there first), then
/// writes `scan.csv`, `heightmap.svg` and prints the fitted plane.
pub fn scan(
    client: &mut Client,
    params: TaskParamsV2,
    grid: Grid,
    speed: f64,
    out: &Path,
) -> Result<i32, Error> {
    if let Err(e) = grid.validate(MAX_SCAN_POINTS) {
        eprintln!("{e}");
        return Ok(exit::USAGE);
    }
    std::fs::create_dir_all(out).map_err(Error::io(format!("create {}", out.display())))?;
    let (_, state) = client.snapshot()?;
    let d = base_direction(&params, &state);
    let params = TaskParamsV2 {
        direction: d.into(),
        direction_frame: DirectionFrame::Base.as_u32(),
        ..params
    };
    let starts = grid.points();
    let (nx, ny) = grid.counts();
    println!(
        "scan: {nx} × {ny} points, step {} m, from {} along ({:.3}, {:.3}, {:.3})",
        grid.step,
        fmt_point(&grid.origin),
        d.x,
        d.y,
        d.z
    );
    let mut points: Vec<ScanPoint> = Vec::with_capacity(starts.len());
    let mut failure = None;
    for (i, start) in starts.iter().enumerate() {
        let step = move_to(client, *start, speed).and_then(|_| probe_once(client, params));
        match step {
            Ok(r) => {
                let outcome = r.outcome.map_or("none", |o| o.as_str());
                match &r.contact {
                    Some(c) => println!(
                        "point {}/{} at ({:.4}, {:.4}): contact {} ({})",
                        i + 1,
                        starts.len(),
                        start[0],
                        start[1],
                        fmt_point(&c.p),
                        method_name(c)
                    ),
                    None => println!(
                        "point {}/{} at ({:.4}, {:.4}): no contact ({outcome})",
                        i + 1,
                        starts.len(),
                        start[0],
                        start[1]
                    ),
                }
                points.push(ScanPoint {
                    index: i,
                    start: *start,
                    contact: r.contact,
                    outcome,
                    hold_force_n: r.hold_force_n,
                });
            }
            Err(e) => {
                eprintln!("point {}/{}: {e}; the scan stops here", i + 1, starts.len());
                failure = Some(e);
                break;
            }
        }
    }
    write_outputs(out, &points, grid.step, &d)?;
    let contacts: Vec<[f64; 3]> = points
        .iter()
        .filter_map(|p| p.contact.map(|c| c.p))
        .collect();
    println!(
        "{} of {} points with a contact; wrote {} and {}",
        contacts.len(),
        starts.len(),
        out.join("scan.csv").display(),
        out.join("heightmap.svg").display()
    );
    let up = -d;
    match fit_plane(&contacts, up.into()) {
        Some(f) => print_fit(&f, &grid),
        None => println!("fitted plane: none (fewer than 3 contacts, or all on a line)"),
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(exit::OK),
    }
}

fn print_fit(f: &PlaneFit, grid: &Grid) {
    let (cx, cy) = (
        grid.origin[0] + grid.size[0] / 2.0,
        grid.origin[1] + grid.size[1] / 2.0,
    );
    let h = f
        .z_at(cx, cy)
        .map_or_else(|| "—".to_string(), |z| format!("{z:.5} m"));
    println!(
        "fitted plane: height {h} at the grid centre ({cx:.4}, {cy:.4}), normal ({:.4}, {:.4}, \
         {:.4}), tilt {:.3}° from the approach axis, residual RMS {:.3} mm (max {:.3} mm)",
        f.normal[0],
        f.normal[1],
        f.normal[2],
        f.tilt_rad.to_degrees(),
        f.rms_m * 1e3,
        f.max_m * 1e3
    );
}

fn write_outputs(
    out: &Path,
    points: &[ScanPoint],
    step: f64,
    d: &Vector3<f64>,
) -> Result<(), Error> {
    let csv = out.join("scan.csv");
    let mut f =
        std::fs::File::create(&csv).map_err(Error::io(format!("create {}", csv.display())))?;
    let mut text = String::from(SCAN_CSV_HEADER);
    text.push('\n');
    for p in points {
        text.push_str(&scan_csv_line(p));
        text.push('\n');
    }
    f.write_all(text.as_bytes())
        .map_err(Error::io(format!("write {}", csv.display())))?;
    // The map shows the contact's coordinate along the axis against the approach (its height
    // for the default direction).
    let cells: Vec<([f64; 2], Option<f64>)> = points
        .iter()
        .map(|p| {
            (
                [p.start[0], p.start[1]],
                p.contact.map(|c| -d.dot(&Vector3::from(c.p))),
            )
        })
        .collect();
    let svg = out.join("heightmap.svg");
    osif_lab::chart::height_map_svg(&svg, "scan: contact height (mm)", &cells, step)
        .map_err(|e| Error::Plot(e.to_string()))
}
