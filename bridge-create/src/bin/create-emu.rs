//! `create-emu`: an emulated iRobot Create 1 or 2 on a pseudo-terminal. It prints the
//! path of the pty it serves on the first line of stdout, then behaves like the robot at
//! the byte level until killed, with optional faults to test a driver against: dropped
//! bytes, corrupted checksums, a bumper pressed, going silent.

use anyhow::Context;
use bridge_create::emu::Emulator;
use bridge_create::odometry::Model;
use clap::{Parser, ValueEnum};
use nix::fcntl::{FcntlArg, OFlag, fcntl};
use nix::sys::termios::{SetArg, cfmakeraw, tcgetattr, tcsetattr};
use rand::{Rng, SeedableRng};
use std::io::{Read, Write};
use std::time::{Duration, Instant};

#[derive(Clone, Copy, ValueEnum)]
enum ModelArg {
    /// iRobot Create (wheel base 0.258 m).
    Create1,
    /// iRobot Create 2 (wheel base 0.235 m, encoders).
    Create2,
}

/// An emulated iRobot Create on a pseudo-terminal.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// Which robot to behave like.
    #[arg(long, value_enum, default_value = "create2")]
    model: ModelArg,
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
    /// Seed for the faults.
    #[arg(long, default_value_t = 0)]
    seed: u64,
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    for (name, p) in [
        ("--drop-byte-probability", cli.drop_byte_probability),
        ("--corrupt-checksum-probability", cli.corrupt_checksum_probability),
    ] {
        anyhow::ensure!((0.0..=1.0).contains(&p), "{name} must be within 0..=1, got {p}");
    }
    let model = match cli.model {
        ModelArg::Create1 => Model::Create1,
        ModelArg::Create2 => Model::Create2,
    };
    let pty = nix::pty::openpty(None, None).context("cannot open a pseudo-terminal")?;
    let mut raw = tcgetattr(&pty.slave)?;
    cfmakeraw(&mut raw);
    tcsetattr(&pty.slave, SetArg::TCSANOW, &raw)?;
    let path = nix::unistd::ttyname(&pty.slave)?;
    // The slave stays open here too, so the pty lives while clients come and go.
    let _slave = pty.slave;
    fcntl(&pty.master, FcntlArg::F_SETFL(OFlag::O_NONBLOCK))?;
    let mut master = std::fs::File::from(pty.master);
    println!("{}", path.display());
    std::io::stdout().flush()?;

    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(cli.seed);
    let mut emu = Emulator::new(model);
    let start = Instant::now();
    let mut last = Instant::now();
    let mut buf = [0u8; 512];
    loop {
        std::thread::sleep(Duration::from_millis(3));
        let mut replies = Vec::new();
        loop {
            match master.read(&mut buf) {
                Ok(0) => break,
                Ok(n) => replies.extend(emu.feed(&buf[..n])),
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                // EIO: no client has the pty open right now.
                Err(_) => break,
            }
        }
        if cli.bump_after_s.is_some_and(|s| start.elapsed().as_secs_f64() >= s) {
            emu.bumps_wheel_drops |= 0b0011;
        }
        let now = Instant::now();
        let frames = emu.step(now.duration_since(last).as_secs_f64());
        last = now;
        if cli.silent_after_s.is_some_and(|s| start.elapsed().as_secs_f64() >= s) {
            continue;
        }
        let mut out = replies;
        for mut f in frames {
            if rng.random::<f64>() < cli.corrupt_checksum_probability
                && let Some(c) = f.last_mut()
            {
                *c ^= 0x5a;
            }
            out.extend(f);
        }
        if cli.drop_byte_probability > 0.0 {
            out.retain(|_| rng.random::<f64>() >= cli.drop_byte_probability);
        }
        if !out.is_empty() {
            // Nobody reading: the bytes are lost, as on a serial line.
            let _ = master.write(&out);
        }
    }
}
