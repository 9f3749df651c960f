//! Node processes: spawn, watch, and report a node that dies with its name, exit code and
//! last log lines.

use anyhow::Context;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};

const TAIL_LINES: usize = 20;

/// A node running as its own process.
pub struct NodeProcess {
    pub name: String,
    child: Child,
    tail: Arc<Mutex<VecDeque<String>>>,
    log_thread: Option<std::thread::JoinHandle<()>>,
}

impl NodeProcess {
    /// Spawn `program args…`; its stderr goes to `log_file` and its last lines are kept.
    pub fn spawn(
        name: &str,
        program: &Path,
        args: &[String],
        log_file: Option<&Path>,
    ) -> anyhow::Result<Self> {
        Self::spawn_with_env(name, program, args, &[], log_file)
    }

    /// As [`NodeProcess::spawn`], with extra environment variables (credentials). On Linux
    /// the node is killed when the thread that spawned it ends (`PR_SET_PDEATHSIG`): spawn
    /// from the thread that supervises the session.
    pub fn spawn_with_env(
        name: &str,
        program: &Path,
        args: &[String],
        env: &[(String, String)],
        log_file: Option<&Path>,
    ) -> anyhow::Result<Self> {
        // A launcher that is killed (a campaign worker's case, say) takes its nodes along.
        Self::spawn_configured(name, program, args, env, log_file, die_with_parent)
    }

    /// A campaign case's child (`ascent run ...`): it leads its own process group, so
    /// [`NodeProcess::kill_group`] ends it with every node it spawned, and on Linux it is
    /// killed when the thread that spawned it (the worker's) ends.
    pub fn spawn_case(
        name: &str,
        program: &Path,
        args: &[String],
        log_file: &Path,
    ) -> anyhow::Result<Self> {
        Self::spawn_configured(name, program, args, &[], Some(log_file), |cmd| {
            use std::os::unix::process::CommandExt;
            cmd.process_group(0);
            die_with_parent(cmd);
        })
    }

    /// A process that dies with the thread that spawned it (Linux: `PR_SET_PDEATHSIG`), for
    /// the local workers of a campaign: a killed coordinator leaves none behind.
    pub fn spawn_tied(
        name: &str,
        program: &Path,
        args: &[String],
        log_file: &Path,
    ) -> anyhow::Result<Self> {
        Self::spawn_configured(name, program, args, &[], Some(log_file), die_with_parent)
    }

    /// Kill the process's whole group (it and the nodes it spawned), then reap it.
    pub fn kill_group(&mut self) {
        let pid = self.child.id() as i32;
        // SAFETY: kill(2) on our own child's process group.
        unsafe {
            libc::kill(-pid, libc::SIGKILL);
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    fn spawn_configured(
        name: &str,
        program: &Path,
        args: &[String],
        env: &[(String, String)],
        log_file: Option<&Path>,
        configure: impl FnOnce(&mut Command),
    ) -> anyhow::Result<Self> {
        let mut cmd = Command::new(program);
        cmd.args(args)
            .envs(env.iter().map(|(k, v)| (k.as_str(), v.as_str())))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        configure(&mut cmd);
        let mut child = cmd
            .spawn()
            .with_context(|| format!("cannot start node `{name}` ({})", program.display()))?;
        let tail = Arc::new(Mutex::new(VecDeque::new()));
        let stderr = child.stderr.take().expect("stderr is piped");
        let mut log = log_file
            .map(std::fs::File::create)
            .transpose()
            .context("cannot create the node log")?;
        let t = tail.clone();
        let log_thread = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                if let Some(f) = log.as_mut() {
                    use std::io::Write;
                    let _ = writeln!(f, "{line}");
                }
                let mut q = t.lock().unwrap_or_else(|e| e.into_inner());
                if q.len() == TAIL_LINES {
                    q.pop_front();
                }
                q.push_back(line);
            }
        });
        Ok(NodeProcess {
            name: name.to_string(),
            child,
            tail,
            log_thread: Some(log_thread),
        })
    }

    /// Its last log lines.
    pub fn tail(&self) -> Vec<String> {
        self.tail
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .cloned()
            .collect()
    }

    /// `Some(description)` if the process has exited.
    pub fn exited(&mut self) -> Option<String> {
        match self.child.try_wait() {
            Ok(Some(status)) => Some(match status.code() {
                Some(c) => format!("exit code {c}"),
                None => format!("killed ({status})"),
            }),
            Ok(None) => None,
            Err(e) => Some(format!("cannot be waited for: {e}")),
        }
    }

    /// The error to report when a node ended early.
    pub fn death_report(&mut self) -> Option<anyhow::Error> {
        let how = self.exited()?;
        if let Some(t) = self.log_thread.take() {
            let _ = t.join();
        }
        let tail = self.tail();
        Some(anyhow::anyhow!(
            "node `{}` ended early ({how}); its last log lines:\n  {}",
            self.name,
            if tail.is_empty() {
                "(none)".to_string()
            } else {
                tail.join("\n  ")
            }
        ))
    }

    /// Wait up to `timeout` for a clean exit, then kill.
    pub fn finish(&mut self, timeout: std::time::Duration) -> Option<std::process::ExitStatus> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Ok(Some(s)) = self.child.try_wait() {
                if let Some(t) = self.log_thread.take() {
                    let _ = t.join();
                }
                return Some(s);
            }
            if std::time::Instant::now() >= deadline {
                let _ = self.child.kill();
                let _ = self.child.wait();
                return None;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }
}

/// Linux: the child gets SIGKILL when the thread that spawned it ends.
fn die_with_parent(cmd: &mut Command) {
    #[cfg(target_os = "linux")]
    {
        use std::os::unix::process::CommandExt;
        // SAFETY: prctl is async-signal-safe; nothing else runs between fork and exec.
        unsafe {
            cmd.pre_exec(|| {
                if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                    return Err(std::io::Error::last_os_error());
                }
                Ok(())
            });
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = cmd;
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}
