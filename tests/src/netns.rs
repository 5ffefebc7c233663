//! Hosts for tests of what crosses a real network: one network namespace per host, each
//! with its own address on a veth into a bridge in a hub namespace. Cables are pulled by
//! taking a host's veth down at the hub; a partition moves hosts onto a second bridge.
//! The addresses (10.77.0.0/24) exist only inside the namespaces made here, and every
//! namespace is removed when the [`Lab`] is dropped, also when a test fails.
//!
//! Making namespaces needs root. Without it [`Lab::new`] says so ([`crate::skip`]) and
//! returns `None`, and the tests skip, unless `SHOAL_NETNS=require` (CI), which makes that
//! a failure.

use std::process::{Command, Stdio};

/// A set of hosts on one switch.
pub struct Lab {
    prefix: String,
    hosts: usize,
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip")
        .args(args)
        .stdin(Stdio::null())
        .output()
        .map_err(|e| format!("cannot run `ip`: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(format!(
            "`ip {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        ))
    }
}

/// Remove the namespaces of labs whose test process is gone (a test killed with -9).
fn sweep() {
    let Ok(out) = Command::new("ip").args(["netns", "list"]).output() else {
        return;
    };
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let name = line.split_whitespace().next().unwrap_or_default();
        let Some(rest) = name.strip_prefix("shoal-") else {
            continue;
        };
        let pid = rest.split('-').next().and_then(|p| p.parse::<u32>().ok());
        if pid.is_some_and(|p| !std::path::Path::new(&format!("/proc/{p}")).exists()) {
            let _ = ip(&["netns", "del", name]);
        }
    }
}

impl Lab {
    /// Hosts 0..=n (host 0 is the coordinator's, 1..=n the ships'), each at
    /// 10.77.0.<10 + host>, or `None` (said on stderr) where namespaces cannot be made.
    pub fn new(n: usize) -> Option<Lab> {
        static COUNT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        sweep();
        let k = COUNT.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        let lab = Lab {
            prefix: format!("shoal-{}-{k}", std::process::id()),
            hosts: n + 1,
        };
        match lab.build() {
            Ok(()) => Some(lab),
            Err(e) => {
                crate::skip(
                    crate::Tool::Netns,
                    &format!("network namespaces cannot be made (run as root with iproute2): {e}"),
                );
                None
            }
        }
    }

    fn hub(&self) -> String {
        format!("{}-hub", self.prefix)
    }

    /// The namespace of host `h`.
    pub fn ns(&self, h: usize) -> String {
        format!("{}-h{h}", self.prefix)
    }

    /// The address of host `h`.
    pub fn addr(&self, h: usize) -> String {
        format!("10.77.0.{}", 10 + h)
    }

    fn build(&self) -> Result<(), String> {
        let hub = self.hub();
        ip(&["netns", "add", &hub])?;
        ip(&["-n", &hub, "link", "set", "lo", "up"])?;
        for br in ["br0", "br1"] {
            ip(&["-n", &hub, "link", "add", br, "type", "bridge"])?;
            ip(&["-n", &hub, "link", "set", br, "up"])?;
        }
        for h in 0..self.hosts {
            let (ns, port, addr) = (self.ns(h), format!("p{h}"), format!("{}/24", self.addr(h)));
            ip(&["netns", "add", &ns])?;
            ip(&[
                "-n", &hub, "link", "add", &port, "type", "veth", "peer", "name", "eth0", "netns",
                &ns,
            ])?;
            ip(&["-n", &hub, "link", "set", &port, "master", "br0", "up"])?;
            ip(&["-n", &ns, "addr", "add", &addr, "dev", "eth0"])?;
            ip(&["-n", &ns, "link", "set", "eth0", "up"])?;
            ip(&["-n", &ns, "link", "set", "lo", "up"])?;
        }
        Ok(())
    }

    /// A command run inside host `h`'s namespace.
    pub fn command(&self, h: usize, program: &std::path::Path) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.ns(h)]).arg(program);
        c
    }

    /// Pull host `h`'s cable (its port on the switch goes down), or put it back.
    pub fn cable(&self, h: usize, connected: bool) {
        let state = if connected { "up" } else { "down" };
        ip(&["-n", &self.hub(), "link", "set", &format!("p{h}"), state]).expect("switch port");
    }

    /// Put the hosts `apart` on a switch of their own (a partition), or back.
    pub fn partition(&self, apart: &[usize], split: bool) {
        let bridge = if split { "br1" } else { "br0" };
        for h in apart {
            ip(&[
                "-n",
                &self.hub(),
                "link",
                "set",
                &format!("p{h}"),
                "master",
                bridge,
            ])
            .expect("move port");
        }
    }
}

impl Drop for Lab {
    fn drop(&mut self) {
        // Processes left in a namespace keep it alive as a mount, not its links: deleting
        // the name is enough for `ip netns list` to forget it.
        for h in 0..self.hosts {
            let _ = ip(&["netns", "del", &self.ns(h)]);
        }
        let _ = ip(&["netns", "del", &self.hub()]);
    }
}
