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
    pub(crate) child: Child,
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

/// How to start one node, kept so that it can be started again.
#[derive(Debug, Clone)]
pub struct SpawnSpec {
    pub name: String,
    pub program: std::path::PathBuf,
    pub args: Vec<String>,
    pub env: Vec<(String, String)>,
    /// Its log; the n-th restart logs to `<stem>.restart<n>.log` beside it.
    pub log: std::path::PathBuf,
}

impl SpawnSpec {
    fn log_of(&self, restart: u32) -> std::path::PathBuf {
        if restart == 0 {
            return self.log.clone();
        }
        let stem = self
            .log
            .file_stem()
            .map_or("node".into(), |s| s.to_string_lossy().into_owned());
        self.log
            .with_file_name(format!("{stem}.restart{restart}.log"))
    }
}

/// What [`Supervised::poll`] found.
#[derive(Debug)]
pub enum Poll {
    /// Running, or killed and waiting for its restart time.
    Running,
    /// The node died and was started again (with `--rejoin`): the restart's number and how
    /// the previous process ended.
    Restarted { restart: u32, how: String },
    /// The node the launcher killed on purpose (`[faults] kill`) ended and is not restarted:
    /// the session goes on without it.
    Gone { how: String },
}

/// A node process under the launch file's restart policy.
pub struct Supervised {
    pub spec: SpawnSpec,
    pub policy: crate::launch_file::RestartPolicy,
    pub max_restarts: u32,
    pub restarts: u32,
    process: Option<NodeProcess>,
    /// The launcher killed the current process itself.
    killed: bool,
    /// A killed node's restart waits until the plant's time reaches this ([`KillFault::down_s`]).
    ///
    /// [`KillFault::down_s`]: crate::launch_file::KillFault::down_s
    restart_at_s: Option<f64>,
}

impl Supervised {
    pub fn start(
        spec: SpawnSpec,
        policy: crate::launch_file::RestartPolicy,
        max_restarts: u32,
    ) -> anyhow::Result<Self> {
        let p = NodeProcess::spawn_with_env(
            &spec.name,
            &spec.program,
            &spec.args,
            &spec.env,
            Some(&spec.log),
        )?;
        Ok(Supervised {
            spec,
            policy,
            max_restarts,
            restarts: 0,
            process: Some(p),
            killed: false,
            restart_at_s: None,
        })
    }

    /// SIGKILL the node (fault injection); its restart, if any, not before the plant's time
    /// `restart_at_s` (at once if `None`). `false` if it was not running.
    pub fn kill(&mut self, restart_at_s: Option<f64>) -> bool {
        let Some(p) = self.process.as_mut() else {
            return false;
        };
        if p.exited().is_some() {
            return false;
        }
        let _ = p.child.kill();
        self.killed = true;
        self.restart_at_s = restart_at_s;
        true
    }

    /// Check the process: restart it if it died and the policy allows, report a killed one
    /// as gone, and fail with the node's name, exit code and last log lines otherwise.
    pub fn poll(&mut self, now_s: f64) -> anyhow::Result<Poll> {
        let Some(p) = self.process.as_mut() else {
            return Ok(Poll::Running);
        };
        let Some(how) = p.exited() else {
            return Ok(Poll::Running);
        };
        // On failure only: a non-zero exit or a signal (a clean exit is not restarted).
        let restartable = self.policy == crate::launch_file::RestartPolicy::OnFailure
            && self.restarts < self.max_restarts
            && how != "exit code 0";
        if !restartable {
            if self.killed {
                let mut p = self.process.take().expect("checked");
                p.finish(std::time::Duration::from_secs(1));
                return Ok(Poll::Gone { how });
            }
            return Err(p.death_report().expect("it has exited"));
        }
        if self.killed
            && self
                .restart_at_s
                .is_some_and(|t| !ascent_plant::barrier::reached(now_s, t))
        {
            return Ok(Poll::Running);
        }
        let mut old = self.process.take().expect("checked");
        old.finish(std::time::Duration::from_secs(1));
        self.restarts += 1;
        self.restart_at_s = None;
        self.killed = false;
        let mut args = self.spec.args.clone();
        args.push("--rejoin".into());
        let log = self.spec.log_of(self.restarts);
        tracing::warn!(node = %self.spec.name, %how, restart = self.restarts, "restarting");
        self.process = Some(NodeProcess::spawn_with_env(
            &self.spec.name,
            &self.spec.program,
            &args,
            &self.spec.env,
            Some(&log),
        )?);
        Ok(Poll::Restarted {
            restart: self.restarts,
            how,
        })
    }

    /// Wait up to `timeout` for a clean exit, then kill.
    pub fn finish(&mut self, timeout: std::time::Duration) {
        if let Some(p) = self.process.as_mut() {
            p.finish(timeout);
        }
    }
}
