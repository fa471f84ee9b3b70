//! What the CLI package's system tests and benches share: the binary under test, where
//! the OpenDrift reference data lives and how to compare a trajectory file with it, a
//! run folder read through the output schema, a `launch` under watch, a fleet's
//! certificates, and a real drifter's recorded track and samples.

use std::collections::BTreeMap;
use std::path::PathBuf;

use driftfleet_formats::trajectory_csv::TrajectoryRow;

/// `tests/data/opendrift/NAME` (OpenDrift 1.14.12 reference files, copied from shared/).
pub fn opendrift_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("data/opendrift")
        .join(name)
}

/// The largest distance (m) between corresponding rows of two trajectory sets, after
/// checking that every particle has the same rows (times, inside flags) in both.
pub fn max_trajectory_difference_m(ours: &[TrajectoryRow], reference: &[TrajectoryRow]) -> Result<f64, String> {
    let group = |rows: &[TrajectoryRow]| {
        let mut m: BTreeMap<u64, Vec<TrajectoryRow>> = BTreeMap::new();
        for r in rows {
            m.entry(r.id).or_default().push(*r);
        }
        m
    };
    let (a, b) = (group(ours), group(reference));
    if a.keys().collect::<Vec<_>>() != b.keys().collect::<Vec<_>>() {
        return Err(format!(
            "ids differ: {:?} vs {:?}",
            a.keys().collect::<Vec<_>>(),
            b.keys().collect::<Vec<_>>()
        ));
    }
    let mut worst = 0.0f64;
    for (id, ra) in &a {
        let rb = &b[id];
        if ra.len() != rb.len() {
            return Err(format!(
                "particle {id}: {} rows here, {} in the reference",
                ra.len(),
                rb.len()
            ));
        }
        for (x, y) in ra.iter().zip(rb) {
            if (x.point.t_s - y.point.t_s).abs() > 1e-6 || x.point.inside != y.point.inside {
                return Err(format!(
                    "particle {id}: row at t={} ({}) vs t={} ({})",
                    x.point.t_s, x.point.inside, y.point.t_s, y.point.inside
                ));
            }
            worst = worst.max(x.point.p.distance_m(y.point.p));
        }
    }
    Ok(worst)
}

/// The `driftfleet` executable under test. Each test file names it
/// `const EXE: Exe = Exe(env!("CARGO_BIN_EXE_driftfleet"));`: Cargo sets that variable
/// only for the CLI package's tests and benches, and builds the binary for them first, so
/// a test never runs a stale one.
#[derive(Debug, Clone, Copy)]
pub struct Exe(pub &'static str);

impl Exe {
    pub fn path(&self) -> &std::path::Path {
        std::path::Path::new(self.0)
    }

    /// `driftfleet` as a command, arguments to follow.
    pub fn command(&self) -> std::process::Command {
        std::process::Command::new(self.0)
    }

    /// Runs `driftfleet ARGS…` to its end and fails the test with its stderr, naming
    /// `what`, unless it succeeded; returns its output.
    pub fn ok<I, S>(&self, what: &str, args: I) -> std::process::Output
    where
        I: IntoIterator<Item = S>,
        S: AsRef<std::ffi::OsStr>,
    {
        let out = self
            .command()
            .args(args)
            .output()
            .unwrap_or_else(|e| panic!("{what}: {e}"));
        assert!(out.status.success(), "{what}: {}", String::from_utf8_lossy(&out.stderr));
        out
    }

    /// A fleet's certificates in `dir` for the scenario `args` set
    /// (`driftfleet deploy identities ARGS…`, then deploy/certs/make-certs.sh).
    pub fn fleet_certs(&self, args: &[&str], dir: &std::path::Path) {
        let ids = self.ok("deploy identities", ["deploy", "identities"].iter().chain(args));
        make_certs(dir, String::from_utf8_lossy(&ids.stdout).split_whitespace());
    }

    /// `fixes` written as real drifter `drifter`'s track (`dir/track.csv`) and fed to it by
    /// the in-memory driver: `driftfleet mission --scenario SCENARIO --track ID=… --out
    /// dir/memory`, the reference a live run is held to; returns the track and the folder.
    pub fn mission_with_track(
        &self,
        scenario: &std::path::Path,
        drifter: u32,
        fixes: &[driftfleet_wire::ExternalFix],
        dir: &std::path::Path,
    ) -> (PathBuf, PathBuf) {
        let (track, memory) = (dir.join("track.csv"), dir.join("memory"));
        driftfleet_formats::track_csv::write(&track, fixes).unwrap_or_else(|e| panic!("{e}"));
        let track_flag = format!("{drifter}={}", track.display());
        self.ok(
            "mission --track",
            [
                "mission".as_ref(),
                "--scenario".as_ref(),
                scenario.as_os_str(),
                "--track".as_ref(),
                std::ffi::OsStr::new(&track_flag),
                "--out".as_ref(),
                memory.as_os_str(),
            ],
        );
        (track, memory)
    }

    /// Starts `driftfleet launch --processes ARGS… --out OUT` under watch.
    pub fn launch(&self, args: &[&str], out: &std::path::Path) -> Launch {
        Launch::start(self, args, out)
    }
}

pub use driftfleet_formats::run::{DrifterRow, Summary};

/// A run folder's summary.json, through the schema the CLI writes it with.
pub fn summary(dir: &std::path::Path) -> Summary {
    use driftfleet_formats::run;
    run::read_summary(&dir.join(run::SUMMARY)).unwrap_or_else(|e| panic!("{e}"))
}

/// A run folder's drifters.csv, through the schema the CLI writes it with.
pub fn drifters(dir: &std::path::Path) -> Vec<DrifterRow> {
    use driftfleet_formats::run;
    run::read_drifters(&dir.join(run::DRIFTERS)).unwrap_or_else(|e| panic!("{e}"))
}

/// What must agree between drivers in a run folder: metrics.csv without its wall-time
/// columns (assimilate_s and after), then samples.csv, drifters.csv and links.csv whole.
pub fn deterministic_outputs(dir: &std::path::Path) -> Vec<String> {
    let read = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_else(|e| panic!("{}/{f}: {e}", dir.display()));
    let metrics = read(DETERMINISTIC_FILES[0]);
    let keep = metrics
        .lines()
        .next()
        .and_then(|h| h.split(',').position(|c| c == "assimilate_s"))
        .unwrap_or_else(|| panic!("{}/metrics.csv has no assimilate_s column", dir.display()));
    let metrics: Vec<String> = metrics
        .lines()
        .map(|l| l.split(',').take(keep).collect::<Vec<_>>().join(","))
        .collect();
    let metrics = metrics.join("\n");
    DETERMINISTIC_FILES
        .iter()
        .map(|&f| if f == "metrics.csv" { metrics.clone() } else { read(f) })
        .collect()
}

/// The files [`deterministic_outputs`] reads, in its order.
pub const DETERMINISTIC_FILES: [&str; 4] = ["metrics.csv", "samples.csv", "drifters.csv", "links.csv"];

/// The first of [`DETERMINISTIC_FILES`] whose outputs differ between two runs' folders'
/// [`deterministic_outputs`]; None when they agree.
pub fn first_differing_output(a: &[String], b: &[String]) -> Option<&'static str> {
    DETERMINISTIC_FILES
        .into_iter()
        .zip(a.iter().zip(b))
        .find(|(_, (x, y))| x != y)
        .map(|(f, _)| f)
}

/// A `driftfleet launch --processes …` under watch: its output read line by line (so a
/// test can act when something happens), its processes by role from processes.json.
pub struct Launch {
    child: std::process::Child,
    lines: Option<std::io::Lines<std::io::BufReader<std::process::ChildStdout>>>,
    out: PathBuf,
    pub log: Vec<String>,
}

impl Launch {
    fn start(exe: &Exe, args: &[&str], out: &std::path::Path) -> Launch {
        use std::io::BufRead;
        let mut child = exe
            .command()
            .args(["launch", "--processes"])
            .args(args)
            .arg("--out")
            .arg(out)
            .stdout(std::process::Stdio::piped())
            .spawn()
            .expect("start driftfleet launch");
        let lines = std::io::BufReader::new(child.stdout.take().expect("piped")).lines();
        Launch {
            child,
            lines: Some(lines),
            out: out.to_path_buf(),
            log: Vec::new(),
        }
    }

    /// Reads its output until a line starts with `prefix`; fails the test if it ends first.
    pub fn wait_for_line(&mut self, prefix: &str) {
        let lines = self.lines.as_mut().expect("still reading");
        loop {
            let Some(Ok(line)) = lines.next() else {
                let _ = self.child.kill();
                panic!("launch ended before a line starting {prefix:?}: {:#?}", self.log);
            };
            self.log.push(line.clone());
            if line.starts_with(prefix) {
                return;
            }
        }
    }

    /// The pid of a role's process now (processes.json, rewritten when one is restarted).
    pub fn pid(&self, role: &str) -> i64 {
        let path = self.out.join("processes.json");
        let pids: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        pids[role].as_i64().unwrap_or_else(|| panic!("no {role} in {pids}"))
    }

    /// SIGKILLs a role's process if launch still runs it; returns its pid then.
    pub fn try_kill(&self, role: &str) -> Option<i64> {
        let path = self.out.join("processes.json");
        let pids: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).ok()?).ok()?;
        let pid = pids[role].as_i64()?;
        // SAFETY: kill(2) on a pid launch started and wrote down; no memory is involved.
        (unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) } == 0).then_some(pid)
    }

    /// SIGKILLs a role's process (as a crash would); returns its pid.
    pub fn kill(&self, role: &str) -> i64 {
        let pid = self.pid(role);
        // SAFETY: kill(2) on a pid launch started and wrote down; no memory is involved.
        assert_eq!(
            unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) },
            0,
            "kill {role} ({pid})"
        );
        pid
    }

    /// Waits for it to end (at most `timeout`), draining its output; returns whether it
    /// succeeded and every line it printed.
    pub fn finish(mut self, timeout: std::time::Duration) -> (std::process::ExitStatus, Vec<String>) {
        let lines = self.lines.take().expect("still reading");
        let drain = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
        // On a timeout the panic drops self, which kills launch (and launch its children).
        let status = wait_for_exit(&mut self.child, timeout, "launch");
        let mut log = std::mem::take(&mut self.log);
        log.extend(drain.join().unwrap());
        (status, log)
    }
}

impl Drop for Launch {
    fn drop(&mut self) {
        if matches!(self.child.try_wait(), Ok(None)) {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A child process killed (and reaped) when dropped, so a failing test leaves none behind.
pub struct Killed(pub std::process::Child);

impl Drop for Killed {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// Waits for `child` to exit, failing the test (naming `what`) after `timeout`.
pub fn wait_for_exit(
    child: &mut std::process::Child,
    timeout: std::time::Duration,
    what: &str,
) -> std::process::ExitStatus {
    let started = std::time::Instant::now();
    loop {
        if let Some(s) = child.try_wait().expect("the child's status") {
            return s;
        }
        assert!(
            started.elapsed() < timeout,
            "{what} did not end within {} s",
            timeout.as_secs()
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
}

/// Reads a child's pipe to its end on a thread of its own (a pipe left unread fills, and
/// the child blocks writing to it), giving what it read when joined.
pub fn read_to_end_async(mut pipe: impl std::io::Read + Send + 'static) -> std::thread::JoinHandle<String> {
    std::thread::spawn(move || {
        let mut text = String::new();
        let _ = pipe.read_to_string(&mut text);
        text
    })
}

/// A CA (once) and a certificate per name in `dir`, by deploy/certs/make-certs.sh.
pub fn make_certs<'a>(dir: &std::path::Path, names: impl IntoIterator<Item = &'a str>) {
    let script = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy/certs/make-certs.sh");
    let out = std::process::Command::new("bash")
        .arg(script)
        .arg(dir)
        .args(names)
        .output()
        .expect("deploy/certs/make-certs.sh");
    assert!(
        out.status.success(),
        "make-certs.sh (needs openssl): {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// Fails the test unless python3 can import zenoh (the example drifter peer's need).
pub fn assert_python_has_zenoh() {
    let ok = std::process::Command::new("python3")
        .args(["-c", "import zenoh"])
        .status()
        .is_ok_and(|s| s.success());
    assert!(
        ok,
        "python3 cannot import zenoh: run scripts/install-python-deps.sh (pip install eclipse-zenoh==1.10.2)"
    );
}

/// A realtime rehearsal at 20× with real drifters `external` in the frame
/// [`drifter_track`] is recorded in: a lawnmower ASV for 10 min, 5 s sample windows.
pub fn drifter_scenario(external: &[u32]) -> String {
    format!(
        r#"
seed = 3
[frame]
origin_lat_deg = 60.4
origin_lon_deg = 5.3
rotation_deg = 20.0
[fleet]
asv_time = "10min"
external_drifters = {external:?}
[strategy]
name = "lawnmower"
# Short windows, so that the live run and the in-memory one are compared sample for
# sample on many samples (the auto window would make one of this 5 min track).
[estimate]
sample_window = "5s"
[clock]
mode = "realtime"
speed = 20.0
"#
    )
}

/// A real drifter's recorded track in the region of the frame 60.4° N 5.3° E rotated 20°:
/// 60 fixes 5 s apart with its receiver's accuracy; with `spoof = (k, d)`, fix k moved
/// d metres along x (a spoofed or glitched GPS).
pub fn drifter_track(spoof: Option<(usize, f64)>) -> Vec<driftfleet_wire::ExternalFix> {
    let frame = driftfleet_ocean::GeoFrame::new(60.4, 5.3, 20.0).expect("a valid frame");
    (0..60)
        .map(|k| {
            let jump = spoof.filter(|s| s.0 == k).map_or(0.0, |s| s.1);
            let k = k as f64;
            let (lat, lon) = frame.geographic(driftfleet_ocean::Point::new(
                200.0 + 0.6 * k + 3.0 * (k / 5.0).sin() + jump,
                150.0 + 0.25 * k,
            ));
            driftfleet_wire::ExternalFix {
                time: driftfleet_wire::FixTime::UnixS(1_797_328_800.0 + 5.0 * k),
                lat,
                lon,
                accuracy_m: Some(2.5),
                scalars: Default::default(),
            }
        })
        .collect()
}

/// A source's samples in a run folder (position, components, noise, span; not when they
/// arrived), sorted: what a live run and the same track in memory must share.
pub fn drifter_samples(dir: &std::path::Path, source: &str) -> Vec<String> {
    use driftfleet_formats::run;
    let mut rows: Vec<String> = run::read_samples(&dir.join(run::SAMPLES))
        .unwrap_or_else(|e| panic!("{e}"))
        .iter()
        .filter(|s| s.source.to_string() == source)
        .map(|s| {
            format!(
                "{},{},{},{},{:e},{}",
                s.x_m, s.y_m, s.u_mps, s.v_mps, s.noise_var, s.dt_s
            )
        })
        .collect();
    rows.sort();
    rows
}
