//! A small harness for the integration tests: real `actor`, `learner` and `annotator` processes,
//! each test with its own run dir and iceoryx2 service prefix, killed on drop.

use anyhow::{bail, Context, Result};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Where the workspace's binaries are: $LSI_BIN_DIR, else the target dir this test runs from.
pub fn bin(name: &str) -> PathBuf {
    if let Ok(d) = std::env::var("LSI_BIN_DIR") {
        return PathBuf::from(d).join(name);
    }
    // target/<profile>/deps/<test-exe> → target/<profile>/<name>
    let exe = std::env::current_exe().expect("test exe path");
    let dir = exe.parent().and_then(Path::parent).expect("target dir");
    let p = dir.join(name);
    assert!(p.exists(), "{} not built: run `cargo build --workspace --bins` first (deploy/test.sh does)", p.display());
    p
}

pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// One test's processes and files.
pub struct Run {
    pub dir: tempfile::TempDir,
    pub prefix: String,
    pub preset: String,
    pub actors: usize,
    pub extra: Vec<String>,
    children: Vec<(String, Child)>,
}

impl Run {
    pub fn new(test: &str, actors: usize) -> Self {
        let prefix = format!("t-{test}-{}-{}", std::process::id(), rand_suffix());
        Self {
            dir: tempfile::tempdir().expect("tempdir"),
            prefix,
            preset: "tiny".into(),
            actors,
            // Most tests run without an annotator; those that start one remove this.
            extra: vec!["actor.use_annotator=false".into()],
            children: Vec::new(),
        }
    }

    pub fn path(&self) -> &Path {
        self.dir.path()
    }

    /// The config flags every process of this run shares.
    pub fn common_args(&self) -> Vec<String> {
        let mut a = vec![
            "--preset".into(),
            self.preset.clone(),
            "--run-dir".into(),
            self.path().display().to_string(),
            "--prefix".into(),
            self.prefix.clone(),
            "--set".into(),
            format!("actor.count={}", self.actors),
        ];
        for e in &self.extra {
            a.push("--set".into());
            a.push(e.clone());
        }
        a
    }

    pub fn command(&self, name: &str, args: &[&str]) -> Command {
        let mut c = Command::new(bin(name));
        // Test-specific flags come last so they override the run's shared ones.
        c.args(self.common_args()).args(args);
        c.env("OMP_NUM_THREADS", "1").env("RUST_LOG", "info");
        c
    }

    /// Start a process; its stderr goes to <run dir>/logs/<label>.log.
    pub fn spawn(&mut self, label: &str, name: &str, args: &[&str]) -> Result<u32> {
        let logs = self.path().join("logs");
        std::fs::create_dir_all(&logs)?;
        let log = std::fs::OpenOptions::new().create(true).append(true).open(logs.join(format!("{label}.log")))?;
        let child = self.command(name, args).stdout(Stdio::null()).stderr(log).spawn().with_context(|| format!("spawn {name}"))?;
        let pid = child.id();
        self.children.push((label.to_owned(), child));
        Ok(pid)
    }

    pub fn spawn_learner(&mut self) -> Result<u32> {
        self.spawn("learner", "learner", &[])
    }

    pub fn spawn_actor(&mut self, id: usize, args: &[&str]) -> Result<u32> {
        let mut a = vec!["--id".to_string(), id.to_string()];
        a.extend(args.iter().map(|s| s.to_string()));
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        self.spawn(&format!("actor-{id}"), "actor", &a)
    }

    pub fn log(&self, label: &str) -> String {
        std::fs::read_to_string(self.path().join("logs").join(format!("{label}.log"))).unwrap_or_default()
    }

    pub fn stats_path(&self, name: &str) -> PathBuf {
        self.path().join("stats").join(format!("{name}.json"))
    }

    /// Signal a child by label (the latest one with that label).
    pub fn signal(&mut self, label: &str, sig: i32) -> Result<()> {
        let (_, c) = self.children.iter().rev().find(|(l, _)| l == label).with_context(|| format!("no process {label}"))?;
        // SAFETY: plain kill(2) on a child we own.
        if unsafe { libc::kill(c.id() as i32, sig) } != 0 {
            bail!("kill {label}: {}", std::io::Error::last_os_error());
        }
        Ok(())
    }

    /// Wait for a child to exit, returning its status code (None = killed by a signal).
    pub fn wait(&mut self, label: &str, timeout: Duration) -> Result<Option<i32>> {
        let start = Instant::now();
        let (_, c) = self.children.iter_mut().rev().find(|(l, _)| l == label).with_context(|| format!("no process {label}"))?;
        loop {
            if let Some(s) = c.try_wait()? {
                return Ok(s.code());
            }
            if start.elapsed() > timeout {
                bail!("{label} did not exit within {timeout:?}:\n{}", self.log(label));
            }
            std::thread::sleep(Duration::from_millis(50));
        }
    }

    pub fn is_running(&mut self, label: &str) -> bool {
        self.children.iter_mut().rev().find(|(l, _)| l == label).is_some_and(|(_, c)| matches!(c.try_wait(), Ok(None)))
    }

    /// Stop one process with SIGTERM and require a clean exit.
    pub fn stop(&mut self, label: &str, timeout: Duration) -> Result<()> {
        self.signal(label, libc::SIGTERM)?;
        match self.wait(label, timeout)? {
            Some(0) => Ok(()),
            other => bail!("{label} exited with {other:?}:\n{}", self.log(label)),
        }
    }

    /// Run a one-shot command of this run to completion (killed after a minute: a test must not hang).
    pub fn output(&self, name: &str, args: &[&str]) -> Result<Output> {
        let child = self.command(name, args).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
        let pid = child.id() as i32;
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            let _ = tx.send(child.wait_with_output());
        });
        match rx.recv_timeout(Duration::from_secs(60)) {
            Ok(out) => Ok(out?),
            Err(_) => {
                // SAFETY: plain kill(2) of our own child.
                unsafe { libc::kill(pid, libc::SIGKILL) };
                bail!("{name} {args:?} did not finish within 60 s")
            }
        }
    }
}

impl Drop for Run {
    fn drop(&mut self) {
        for (_, c) in &mut self.children {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// Poll `f` until it returns Some, or fail after `timeout` with `what`.
pub fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> Result<T> {
    let start = Instant::now();
    loop {
        if let Some(v) = f() {
            return Ok(v);
        }
        if start.elapsed() > timeout {
            bail!("timed out after {timeout:?} waiting for {what}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

fn rand_suffix() -> String {
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    format!("{:x}", (t.as_nanos() as u64) & 0xffff_ffff)
}

/// `deploy/local.sh` as a child process; on drop it gets SIGTERM (it stops every process it
/// started), then SIGKILL if it has not exited within 20 s.
pub struct LocalSh {
    pub child: Child,
    /// The run's directory, whose `pids/` names the processes local.sh started.
    pub run: PathBuf,
}

impl LocalSh {
    pub fn new(child: Child, run: &Path) -> Self {
        Self { child, run: run.to_path_buf() }
    }
}

impl Drop for LocalSh {
    /// SIGTERM to local.sh, as a user's Ctrl-C would do; then, because local.sh starts each
    /// process in a session of its own, kill -9 every process group its `pids/` still names: a
    /// test that fails with local.sh dead (or stuck) must not leave the run's processes behind.
    fn drop(&mut self) {
        // Only a child not yet reaped may be signalled: a reaped one's pid may be another's now.
        if matches!(self.child.try_wait(), Ok(None)) {
            // SAFETY: plain kill(2) of our own child, still running.
            unsafe { libc::kill(self.child.id() as i32, libc::SIGTERM) };
        }
        if wait_for("local.sh to stop", Duration::from_secs(20), || self.child.try_wait().ok().flatten()).is_err() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
        let names = std::fs::read_dir(self.run.join("pids")).into_iter().flatten().flatten();
        for name in names.filter_map(|e| e.path().file_stem().map(|s| s.to_string_lossy().into_owned())) {
            if let Some(pid) = local_pid(&self.run, &name).filter(|&p| p > 1) {
                // SAFETY: kill(2) of a process group local.sh started for this run.
                unsafe { libc::kill(-pid, libc::SIGKILL) };
            }
        }
    }
}

/// The pid local.sh recorded for one of its processes (`<run>/pids/<name>.pid`).
pub fn local_pid(run: &Path, name: &str) -> Option<i32> {
    std::fs::read_to_string(run.join("pids").join(format!("{name}.pid"))).ok()?.trim().parse().ok()
}
