//! A folder per hostile-input case and a bounded run of the binary in it (tests/hostile.rs).

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A case's folder: the process runs in `work`; `root` holds only `work`, so a file escaping
/// `work` by `..` shows up beside it.
pub struct Sandbox {
    _root: tempfile::TempDir,
    pub root: PathBuf,
    pub work: PathBuf,
}

impl Sandbox {
    pub fn new() -> Self {
        let root = tempfile::tempdir().unwrap();
        let work = root.path().join("work");
        std::fs::create_dir(&work).unwrap();
        Sandbox {
            root: root.path().to_path_buf(),
            _root: root,
            work,
        }
    }

    pub fn path(&self, name: &str) -> PathBuf {
        self.work.join(name)
    }

    pub fn write(&self, name: &str, text: &str) -> String {
        let p = self.path(name);
        std::fs::write(&p, text).unwrap();
        p.display().to_string()
    }

    pub fn fifo(&self, name: &str) -> String {
        let p = self.path(name);
        let ok = Command::new("mkfifo").arg(&p).status().unwrap().success();
        assert!(ok, "mkfifo");
        p.display().to_string()
    }

    /// Runs gaitlab in `work` with `env`; asserts the exit code, no panic, under 10 s and
    /// nothing outside `work`. Returns stdout and stderr.
    pub fn run_env(&self, args: &[&str], env: &[(&str, &str)], code: i32) -> (String, String) {
        let (status, out, err) = run_bounded(&self.work, args, env);
        assert!(!err.contains("panicked at"), "{args:?} panicked: {err}");
        assert_eq!(
            status,
            Some(code),
            "{args:?}: exit {status:?}, stderr {err}"
        );
        let outside: Vec<_> = std::fs::read_dir(&self.root)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .filter(|n| n != "work")
            .collect();
        assert!(
            outside.is_empty(),
            "{args:?} wrote outside its folder: {outside:?}"
        );
        (out, err)
    }

    pub fn run(&self, args: &[&str], code: i32) -> (String, String) {
        self.run_env(args, &[], code)
    }
}

/// The most resident memory one case may use (kB): the largest input (128 MiB) or walk (1000
/// steps with a trace: 118 MB measured) stays below it.
pub const MAX_RSS_KB: i64 = 400 << 10;

/// Runs the binary, killing it after 10 s (the test then fails) and failing when its peak
/// resident memory passes [`MAX_RSS_KB`]. Exit code None: killed.
#[allow(clippy::zombie_processes)] // every path reaps the child: wait4, or kill then wait
pub fn run_bounded(
    dir: &Path,
    args: &[&str],
    env: &[(&str, &str)],
) -> (Option<i32>, String, String) {
    let out = tempfile::NamedTempFile::new().unwrap();
    let err = tempfile::NamedTempFile::new().unwrap();
    let mut child = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(args)
        .envs(env.iter().copied())
        .current_dir(dir)
        .stdin(Stdio::null())
        .stdout(out.reopen().unwrap())
        .stderr(err.reopen().unwrap())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let pid = child.id() as libc::pid_t;
    let (status, usage) = loop {
        let mut status = 0;
        // SAFETY: an all-zero rusage is valid; wait4 fills it for our own child `pid`.
        let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
        // SAFETY: valid pointers to locals; WNOHANG returns 0 while the child runs.
        let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
        assert!(r >= 0, "wait4: {}", std::io::Error::last_os_error());
        if r == pid {
            break (status, usage);
        }
        if start.elapsed() > Duration::from_secs(10) {
            child.kill().unwrap();
            child.wait().unwrap();
            panic!("{args:?} ran over 10 s");
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    assert!(
        usage.ru_maxrss <= MAX_RSS_KB,
        "{args:?} peaked at {} kB resident, over {MAX_RSS_KB} kB",
        usage.ru_maxrss
    );
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    let read = |f: &tempfile::NamedTempFile| std::fs::read_to_string(f.path()).unwrap();
    (code, read(&out), read(&err))
}
