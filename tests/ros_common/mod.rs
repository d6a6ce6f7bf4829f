//! Helpers of the ROS 2 integration tests: the namespace check, starting the built
//! `crossway` binary, signals, and a test-side DDS participant.
//!
//! Every test opens DDS sockets: run them only inside a private network namespace. They are
//! `#[ignore]`d, so a plain `cargo test` leaves them out, and fail (never pass) when run
//! outside one; `.ci/run` runs them inside one:
//! `unshare -rn sh -c 'ip link set lo up; ip link set lo multicast on;
//!  ip route add 224.0.0.0/4 dev lo; exec cargo test --release -- --include-ignored'`

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use crossway::ros::dds::{DdsConfig, DdsContext, DiscoveryRange};
use crossway::ros::msgs::RosMessage;
use ros2_client::{MessageTypeName, Node};

/// True when the only network interface is loopback (a private namespace).
pub fn in_private_netns() -> bool {
    match std::fs::read_to_string("/proc/self/net/dev") {
        Ok(text) => text
            .lines()
            .skip(2)
            .filter_map(|l| l.split(':').next())
            .all(|name| name.trim() == "lo"),
        Err(_) => false,
    }
}

/// Fails the test outside a private namespace (a DDS test never runs on a real network,
/// and never passes without running).
pub fn require_private_netns(test: &str) {
    assert!(
        in_private_netns(),
        "{test} opens DDS sockets: run it only inside a private network namespace with only \
         loopback (see tests/ros_common/mod.rs)"
    );
}

/// A scratch directory for one test.
pub fn scratch(test: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("crossway-{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// A child process of the built binary, killed when dropped; stderr goes to a file.
pub struct Proc {
    pub child: Child,
    pub stderr_path: PathBuf,
    pub stdout_path: PathBuf,
}

impl Proc {
    /// Starts `crossway ARGS` on DDS domain `domain`.
    pub fn start(dir: &Path, tag: &str, domain: u16, args: &[&str]) -> Proc {
        let stderr_path = dir.join(format!("{tag}.stderr"));
        let stdout_path = dir.join(format!("{tag}.stdout"));
        let child = Command::new(env!("CARGO_BIN_EXE_crossway"))
            .args(args)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("RUST_LOG", "info,rustdds=warn,ros2_client=warn")
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .stdin(Stdio::null())
            .stdout(std::fs::File::create(&stdout_path).unwrap())
            .stderr(std::fs::File::create(&stderr_path).unwrap())
            .spawn()
            .expect("start crossway");
        Proc {
            child,
            stderr_path,
            stdout_path,
        }
    }

    /// Sends `signal` (SIGINT, SIGTERM, SIGKILL).
    pub fn signal(&self, signal: i32) {
        // SAFETY: plain kill(2) on our own child's pid.
        unsafe {
            libc::kill(self.child.id() as libc::pid_t, signal);
        }
    }

    /// Waits up to `timeout` for the exit.
    pub fn wait_timeout(&mut self, timeout: Duration) -> Option<ExitStatus> {
        let end = Instant::now() + timeout;
        loop {
            if let Ok(Some(st)) = self.child.try_wait() {
                return Some(st);
            }
            if Instant::now() > end {
                return None;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// Waits up to `timeout` for the process to exit, and fails the test unless it exited
    /// successfully (`what` names it in the message, with its stderr).
    pub fn expect_success(&mut self, timeout: Duration, what: &str) {
        let st = self.wait_timeout(timeout);
        assert!(
            st.is_some_and(|s| s.success()),
            "{what}: {st:?}\n{}",
            self.stderr()
        );
    }

    /// Sends SIGINT and fails the test unless the process then exits successfully within
    /// 20 s (how `crossway serve` must stop).
    pub fn interrupt_and_expect_clean_stop(&mut self) {
        self.signal(libc::SIGINT);
        self.expect_success(
            Duration::from_secs(20),
            "serve did not stop cleanly on SIGINT",
        );
    }

    /// Everything written to stderr so far.
    pub fn stderr(&self) -> String {
        std::fs::read_to_string(&self.stderr_path).unwrap_or_default()
    }

    /// Everything written to stdout so far.
    pub fn stdout(&self) -> String {
        std::fs::read_to_string(&self.stdout_path).unwrap_or_default()
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A DDS participant of the test itself on `domain` (localhost discovery).
pub fn test_context(domain: u16) -> DdsContext {
    DdsContext::create(DdsConfig {
        domain_id: domain,
        range: DiscoveryRange::Localhost,
    })
    .expect("test DDS context")
}

/// The ROS type name of `M`.
pub fn msg_type<M: RosMessage>() -> MessageTypeName {
    MessageTypeName::new(M::PACKAGE, M::NAME)
}

/// A subscription of the test on `topic`.
pub fn subscribe<M: RosMessage + ros2_client::Message>(
    node: &mut Node,
    topic: &str,
    qos: &ros2_client::QosProfile,
) -> ros2_client::Subscription<M> {
    let t = node
        .create_topic(
            &ros2_client::Name::parse(topic).unwrap(),
            msg_type::<M>(),
            qos,
        )
        .unwrap();
    node.create_subscription::<M>(&t, None).unwrap()
}

/// A publisher of the test on `topic`.
pub fn publisher<M: serde::Serialize>(
    node: &mut Node,
    topic: &str,
    ty: MessageTypeName,
    qos: &ros2_client::QosProfile,
) -> ros2_client::Publisher<M> {
    let t = node
        .create_topic(&ros2_client::Name::parse(topic).unwrap(), ty, qos)
        .unwrap();
    node.create_publisher::<M>(&t, None).unwrap()
}

/// Waits until `f` returns Some, polling every 5 ms, or panics after `timeout`.
pub fn wait_for<T>(what: &str, timeout: Duration, mut f: impl FnMut() -> Option<T>) -> T {
    let end = Instant::now() + timeout;
    loop {
        if let Some(t) = f() {
            return t;
        }
        assert!(Instant::now() < end, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(5));
    }
}
