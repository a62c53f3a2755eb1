//! `create-emu`: an emulated iRobot Create 1 or 2 on a pseudo-terminal. It prints the
//! path of the pty it serves on the first line of stdout (and `--link` points a stable
//! path at it), then behaves like the robot at the byte level until SIGINT or SIGTERM,
//! with optional faults to test a driver against: dropped bytes, corrupted checksums, a
//! bumper pressed, going silent, and a disconnect (the pty goes away, as an unplugged
//! USB cable's does, and with `--reconnect-after-s` a new one comes back). On exit it
//! prints one JSON line: the OI mode, the wheel speeds, the body's true pose, the faults injected, and the times
//! between drive commands (the host's control loop as the robot sees it).

use anyhow::Context;
use bridge_create::emu::Emulator;
use bridge_create::odometry::Model;
use clap::Parser;
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::poll::{PollFd, PollFlags, PollTimeout, poll};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use rand::{Rng, SeedableRng};
use std::io::{Read, Write};
use std::os::fd::{AsFd, OwnedFd};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// An emulated iRobot Create on a pseudo-terminal.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// Which robot to behave like.
    #[arg(long, value_enum, default_value = "create2")]
    model: Model,
    /// Also make PATH a symbolic link to the pty (replaced if it exists, removed on
    /// exit), like a /dev/serial/by-id/ link, so a host can reopen the same path.
    #[arg(long)]
    link: Option<PathBuf>,
    /// Chance that each byte the robot sends is dropped.
    #[arg(long, default_value_t = 0.0)]
    drop_byte_probability: f64,
    /// Chance that a stream frame's checksum is corrupted.
    #[arg(long, default_value_t = 0.0)]
    corrupt_checksum_probability: f64,
    /// Stop sending anything after this long, s (the robot goes silent).
    #[arg(long)]
    silent_after_s: Option<f64>,
    /// Press the front bumper after this long, s (and keep it pressed).
    #[arg(long)]
    bump_after_s: Option<f64>,
    /// Close the pty after this long, s (the cable is pulled; the robot keeps driving).
    #[arg(long)]
    disconnect_after_s: Option<f64>,
    /// After a disconnect, open a new pty this much later, s, repoint --link at it and
    /// print its path (the cable is plugged back in).
    #[arg(long, requires = "disconnect_after_s")]
    reconnect_after_s: Option<f64>,
    /// Seed for the faults.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

/// A pseudo-terminal: the master the emulator serves, and the slave kept open here so
/// the pty lives while hosts come and go.
struct Pty {
    master: std::fs::File,
    _slave: OwnedFd,
}

fn open_pty(link: Option<&Path>) -> anyhow::Result<Pty> {
    let pty = nix::pty::openpty(None, None).context("cannot open a pseudo-terminal")?;
    let mut raw = tcgetattr(&pty.slave)?;
    cfmakeraw(&mut raw);
    tcsetattr(&pty.slave, SetArg::TCSANOW, &raw)?;
    let path = nix::unistd::ttyname(&pty.slave)?;
    fcntl(&pty.master, FcntlArg::F_SETFL(OFlag::O_NONBLOCK))?;
    if let Some(link) = link {
        let _ = std::fs::remove_file(link);
        std::os::unix::fs::symlink(&path, link).with_context(|| format!("--link {}", link.display()))?;
    }
    println!("{}", path.display());
    std::io::stdout().flush()?;
    Ok(Pty {
        master: std::fs::File::from(pty.master),
        _slave: pty.slave,
    })
}

/// What the run saw, for the exit line.
#[derive(Default)]
struct Tally {
    frames_sent: u64,
    frames_corrupted: u64,
    bytes_dropped: u64,
    disconnects: u64,
    command_intervals_ms: Vec<f64>,
    last_command: Option<Instant>,
}

/// The `q`-quantile of sorted values.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

fn summary(model: Model, emu: &Emulator, t: &Tally) -> String {
    let mut iv = t.command_intervals_ms.clone();
    iv.sort_by(f64::total_cmp);
    let mean = if iv.is_empty() {
        0.0
    } else {
        iv.iter().sum::<f64>() / iv.len() as f64
    };
    let sd = if iv.len() < 2 {
        0.0
    } else {
        (iv.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (iv.len() - 1) as f64).sqrt()
    };
    format!(
        concat!(
            r#"{{"model":"{}","mode":"{:?}","wheels_mm_s":[{},{}],"pose":{{"x_m":{:.6},"y_m":{:.6},"heading_rad":{:.6}}},"#,
            r#""drive_commands":{},"command_interval_ms":{{"mean":{:.3},"sd":{:.3},"p50":{:.3},"p99":{:.3},"max":{:.3}}},"#,
            r#""frames_sent":{},"frames_corrupted":{},"bytes_dropped":{},"disconnects":{}}}"#
        ),
        match model {
            Model::Create1 => "create1",
            Model::Create2 => "create2",
        },
        emu.mode(),
        emu.wheels_mm_s().0,
        emu.wheels_mm_s().1,
        emu.pose.0,
        emu.pose.1,
        emu.pose.2,
        emu.drive_commands(),
        mean,
        sd,
        quantile(&iv, 0.5),
        quantile(&iv, 0.99),
        iv.last().copied().unwrap_or(0.0),
        t.frames_sent,
        t.frames_corrupted,
        t.bytes_dropped,
        t.disconnects,
    )
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    for (name, p) in [
        ("--drop-byte-probability", cli.drop_byte_probability),
        ("--corrupt-checksum-probability", cli.corrupt_checksum_probability),
    ] {
        anyhow::ensure!((0.0..=1.0).contains(&p), "{name} must be within 0..=1, got {p}");
    }
    let model = cli.model;
    let quit = Arc::new(AtomicBool::new(false));
    let q = quit.clone();
    ctrlc::set_handler(move || q.store(true, Ordering::SeqCst)).context("cannot install the signal handler")?;

    let mut pty = Some(open_pty(cli.link.as_deref())?);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cli.seed);
    let mut emu = Emulator::new(model);
    let mut tally = Tally::default();
    let start = Instant::now();
    let mut last = Instant::now();
    let mut buf = [0u8; 512];
    while !quit.load(Ordering::SeqCst) {
        let elapsed_s = start.elapsed().as_secs_f64();
        let unplugged = cli.disconnect_after_s.is_some_and(|d| elapsed_s >= d)
            && cli
                .reconnect_after_s
                .is_none_or(|r| elapsed_s < cli.disconnect_after_s.unwrap_or(0.0) + r);
        match (&pty, unplugged) {
            (Some(_), true) => {
                pty = None;
                tally.disconnects += 1;
                if let Some(link) = &cli.link {
                    let _ = std::fs::remove_file(link);
                }
            }
            (None, false) => pty = Some(open_pty(cli.link.as_deref())?),
            _ => {}
        }
        let mut replies = Vec::new();
        if let Some(p) = pty.as_mut() {
            // Wake at once when the host writes, so command times are measured sharply.
            let mut fds = [PollFd::new(p.master.as_fd(), PollFlags::POLLIN)];
            let _ = poll(&mut fds, PollTimeout::from(2u8));
            loop {
                match p.master.read(&mut buf) {
                    Ok(0) => break,
                    Ok(n) => {
                        let before = emu.drive_commands();
                        replies.extend(emu.feed(&buf[..n]));
                        if emu.drive_commands() > before {
                            let now = Instant::now();
                            if let Some(t) = tally.last_command.replace(now) {
                                tally
                                    .command_intervals_ms
                                    .push(now.duration_since(t).as_secs_f64() * 1e3);
                            }
                        }
                    }
                    // WouldBlock: nothing more; EIO: no host has the pty open right now.
                    Err(_) => break,
                }
            }
        } else {
            std::thread::sleep(Duration::from_millis(2));
        }
        if cli.bump_after_s.is_some_and(|s| elapsed_s >= s) {
            emu.bumps_wheel_drops |= 0b0011;
        }
        let now = Instant::now();
        let frames = emu.step(now.duration_since(last).as_secs_f64());
        last = now;
        let Some(p) = pty.as_mut() else { continue };
        if cli.silent_after_s.is_some_and(|s| elapsed_s >= s) {
            continue;
        }
        let mut out = replies;
        for mut f in frames {
            tally.frames_sent += 1;
            if rng.random::<f64>() < cli.corrupt_checksum_probability
                && let Some(c) = f.last_mut()
            {
                *c ^= 0x5a;
                tally.frames_corrupted += 1;
            }
            out.extend(f);
        }
        if cli.drop_byte_probability > 0.0 {
            let before = out.len();
            out.retain(|_| rng.random::<f64>() >= cli.drop_byte_probability);
            tally.bytes_dropped += (before - out.len()) as u64;
        }
        if !out.is_empty() {
            // Nobody reading: the bytes are lost, as on a serial line.
            let _ = p.master.write(&out);
        }
    }
    if let Some(link) = &cli.link {
        let _ = std::fs::remove_file(link);
    }
    println!("{}", summary(model, &emu, &tally));
    Ok(())
}
