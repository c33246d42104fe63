#!/usr/bin/env bash
# The Debian package, end to end, as a robot PC's administrator uses it: build it with cargo-deb,
# list it, install it with dpkg, check the unit (systemd-analyze verify, when present), run the
# installed osifd (the installed /etc/osif/osifd.toml: the simulated Panda, in lockstep) as the
# osif user with the installed `osif probe` against it as that user, stop it, purge the package
# and check that nothing is left behind.
#
# It installs a package and creates a system user: it runs only as root with dpkg, and only when
# asked (CI=true, as .ci/run runs, or OSIF_PACKAGE_TEST=1); otherwise it prints SKIPPED. The
# installed daemon runs in a private mount namespace with its own /tmp and /dev/shm, so the
# host's iceoryx2 files (another user's /tmp/iceoryx2) neither block it nor see it.
# Output: target/debian/osif_*.deb, target/debian/contents.txt (dpkg-deb -c) and
# target/debian/install-probe-purge.log.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "${1:-}" = "--in-namespace" ]; then
  in_namespace=1
  deb=$(realpath "$2")
else
  in_namespace=0
fi

step() { echo "-- $*"; }
fail() {
  echo "test-package: FAILED: $*" >&2
  exit 1
}

# ---- outside: guard, build, package, then the rest in a private namespace -------------------
if [ "$in_namespace" = 0 ]; then
  if [ "$(id -u)" != 0 ] || ! command -v dpkg >/dev/null; then
    echo "test-package: SKIPPED (needs root and dpkg)"
    exit 0
  fi
  if [ "${CI:-}" != true ] && [ "${OSIF_PACKAGE_TEST:-}" != 1 ]; then
    echo "test-package: SKIPPED (installs a package and a system user: set OSIF_PACKAGE_TEST=1)"
    exit 0
  fi
  if dpkg-query -W -f='${Status}' osif 2>/dev/null | grep -q installed; then
    fail "a package osif is installed already; purge it first (dpkg --purge osif)"
  fi
  getent passwd osif >/dev/null && fail "a user osif exists already; this test creates its own"
  cargo deb --version >/dev/null 2>&1 || fail "cargo-deb missing: cargo install cargo-deb --locked"
  step "build the binaries (release)"
  cargo build --release --locked -p osif-cli -p osif-daemon --bin osif --bin osifd
  step "cargo deb"
  rm -f target/debian/osif_*.deb
  cargo deb -p osif-cli --no-build --strip --output target/debian/
  deb=$(ls target/debian/osif_*.deb)
  step "dpkg-deb -c $deb (also in target/debian/contents.txt)"
  dpkg-deb -c "$deb" | tee target/debian/contents.txt
  dpkg-deb -I "$deb"
  log=target/debian/install-probe-purge.log
  unshare --mount true 2>/dev/null ||
    fail "cannot create a mount namespace (unshare --mount): the installed daemon needs its own /tmp and /dev/shm here"
  unshare --mount --propagation private "$0" --in-namespace "$deb" 2>&1 | tee "$log"
  exit "${PIPESTATUS[0]}"
fi

# ---- inside the namespace: install, run, probe, purge ---------------------------------------
mount -t tmpfs -o mode=1777 osif-test-tmp /tmp
mount -t tmpfs -o mode=1777 osif-test-shm /dev/shm
work=$(mktemp -d)
daemon_pid=""
cleanup() {
  if [ -z "$daemon_pid" ] && [ -s "$work/osifd.pid" ] 2>/dev/null; then
    daemon_pid=$(cat "$work/osifd.pid")
  fi
  if [ -n "$daemon_pid" ] && kill -0 "$daemon_pid" 2>/dev/null; then
    kill -KILL "$daemon_pid" 2>/dev/null || true
  fi
  # Never leave the package installed when a step failed.
  if dpkg-query -W -f='${Status}' osif 2>/dev/null | grep -q installed; then
    dpkg --purge osif >/dev/null 2>&1 || true
  fi
}
trap cleanup EXIT

step "dpkg -i $deb"
dpkg -i "$deb"
as_osif() { runuser -u osif -- "$@"; }

step "what the package installed"
getent passwd osif || fail "no osif user after install"
getent group osif || fail "no osif group after install"
for f in /usr/bin/osifd /usr/bin/osif /etc/osif/osifd.toml /etc/security/limits.d/osif.conf \
  /usr/lib/systemd/system/osifd.service /usr/share/osif/models/panda.urdf \
  /usr/share/osif/scenarios/probe-10n.toml /usr/share/doc/osif/deploy.md /var/lib/osif; do
  [ -e "$f" ] || fail "$f not installed"
done
dpkg-query -W -f='conffiles:${Conffiles}\n' osif
dpkg-query -W -f='${Conffiles}' osif | grep -q ' /etc/osif/osifd.toml ' ||
  fail "/etc/osif/osifd.toml is not a conffile"
[ "$(stat -c %U /var/lib/osif)" = osif ] || fail "/var/lib/osif is not the osif user's"
step "the installed configuration is the built-in reference one and is valid"
/usr/bin/osifd --print-config | cmp - /etc/osif/osifd.toml || fail "/etc/osif/osifd.toml differs"
as_osif /usr/bin/osifd --config /etc/osif/osifd.toml --check-config
as_osif /usr/bin/osif builtin list
step "the limits reach a login of the osif user (rtprio, memlock)"
limits=$(as_osif bash -c 'echo "$(ulimit -r) $(ulimit -l)"')
echo "osif user: rtprio memlock = $limits"
if bash -c 'ulimit -r 99' 2>/dev/null; then
  [ "$limits" = "99 unlimited" ] || fail "limits of the osif user: $limits, expected 99 unlimited"
else
  # pam_limits cannot raise a hard limit without CAP_SYS_RESOURCE (some containers).
  echo "not checked: this machine cannot raise resource limits (no CAP_SYS_RESOURCE)"
fi

if command -v systemd-analyze >/dev/null; then
  step "systemd-analyze verify osifd.service"
  out=$(systemd-analyze verify --man=no /usr/lib/systemd/system/osifd.service 2>&1 || true)
  echo "$out"
  # Lines about the host's own units are not ours.
  if echo "$out" | grep 'osifd.service' | grep -v 'Failed to create /init.scope' | grep -q .; then
    fail "systemd-analyze verify reports the unit"
  fi
else
  step "systemd-analyze not installed: the unit is not verified"
fi

step "osifd as the osif user (installed config, simulated Panda, lockstep), in /var/lib/osif"
cd /var/lib/osif
chmod 755 "$work"
install -o osif -m 644 /dev/null "$work/osifd.pid"
as_osif sh -c "echo \$\$ > '$work/osifd.pid'; exec /usr/bin/osifd --config /etc/osif/osifd.toml --clock lockstep" \
  >"$work/osifd.log" 2>&1 &
runner=$!
for _ in $(seq 600); do
  [ -s "$work/osifd.pid" ] && break
  sleep 0.1
done
[ -s "$work/osifd.pid" ] || { cat "$work/osifd.log"; fail "osifd did not start"; }
daemon_pid=$(cat "$work/osifd.pid")
up=0
for _ in $(seq 240); do
  kill -0 "$daemon_pid" 2>/dev/null || { cat "$work/osifd.log"; fail "osifd exited early"; }
  if as_osif /usr/bin/osif status >/dev/null 2>&1; then
    up=1
    break
  fi
  sleep 0.5
done
[ "$up" = 1 ] || { cat "$work/osifd.log"; fail "osifd did not answer osif status within 120 s"; }
as_osif /usr/bin/osif status
step "osif probe as the osif user"
set +e
timeout 600 runuser -u osif -- /usr/bin/osif probe --timeout 120
probe=$?
set -e
step "stop osifd (SIGTERM)"
kill -TERM "$daemon_pid"
set +e
wait "$runner"
daemon_exit=$?
set -e
daemon_pid=""
echo "osifd exit status $daemon_exit; its log:"
cat "$work/osifd.log"
[ "$probe" = 0 ] || fail "osif probe exited $probe"
[ "$daemon_exit" = 0 ] || fail "osifd exited $daemon_exit after SIGTERM"
cd /
rm -rf "$work"

step "an edited conffile survives reinstalling; dpkg --remove keeps it and the user"
echo "# edited by the administrator" >>/etc/osif/osifd.toml
dpkg -i "$deb" </dev/null
grep -q "edited by the administrator" /etc/osif/osifd.toml || fail "reinstalling replaced the edited conffile"
dpkg --remove osif </dev/null
[ ! -e /usr/bin/osifd ] || fail "dpkg --remove left /usr/bin/osifd"
grep -q "edited by the administrator" /etc/osif/osifd.toml || fail "dpkg --remove deleted the conffile"
getent passwd osif >/dev/null || fail "dpkg --remove deleted the osif user (only a purge does)"

step "dpkg --purge osif"
dpkg --purge osif
step "what is left"
left=0
for f in /usr/bin/osifd /usr/bin/osif /etc/osif /etc/security/limits.d/osif.conf \
  /usr/lib/systemd/system/osifd.service /usr/share/osif /usr/share/doc/osif /var/lib/osif \
  /tmp/iceoryx2; do
  if [ -e "$f" ]; then
    echo "left: $f"
    left=1
  fi
done
getent passwd osif && { echo "left: user osif"; left=1; }
getent group osif && { echo "left: group osif"; left=1; }
orphans=$(find /tmp /dev/shm -nouser 2>/dev/null || true)
[ -z "$orphans" ] || { echo "left, owned by no user: $orphans"; left=1; }
dpkg-query -W osif >/dev/null 2>&1 && { echo "left: dpkg still knows osif"; left=1; }
[ "$left" = 0 ] || fail "the purge left files behind"
echo "nothing left"
echo "test-package: PASSED"
