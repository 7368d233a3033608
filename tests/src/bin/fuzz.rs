//! `fuzz`: fuzzing on the stable toolchain. A seeded mutation loop (PCG) over every parser and
//! state machine that takes input from outside: the packet decoder, the client link and the
//! firmware server state machines, the bridge's command guard, the scenario parser, the CSV path
//! parser and the mission requests. Each input runs under `catch_unwind`; a panic is reported
//! with the input (written to `--out`, default `./fuzz-crashes/`), and the run exits non-zero.
//! Invariants checked besides "no panic":
//! - decoder: after any corruption, every clean packet of the next second (100 ms apart) comes
//!   out, but at most the one the corruption overlaps;
//! - guard: every setpoint is finite and within the limits (compared with `<=`);
//! - config: an accepted scenario keeps 20 closed-loop steps finite;
//! - csv: an accepted path samples finitely at any time;
//! - mission: whatever a client sends, the controller answers and keeps its commands finite.
//!
//! `fuzz --iterations 1000000` for a long run; CI runs each target for 300,000 inputs with the
//! release build (the cores and decoders overflow-checked in it), with a seed that changes
//! every day. It needs nothing from the source tree: the scenario seeds are built in
//! (`--scenarios DIR` adds more).

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;

use aria_protocol::command;
use aria_protocol::link::{Link, LinkConfig};
use aria_protocol::packet::{Decoder, Packet};
use aria_protocol::server::{Server, ServerConfig};
use aria_protocol::sip::Sip;
use bridge_serial::watchdog::{CommandGuard, Limits, Verdict};
use clap::Parser;
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use shared_types::config::Scenario;

#[derive(Parser, Debug)]
#[command(
    name = "fuzz",
    version,
    about = "Seeded mutation fuzzing of the decoders, state machines and parsers (stable toolchain)"
)]
struct Cli {
    /// Targets (default: all): decoder, link, server, guard, config, csv, mission.
    targets: Vec<String>,
    /// Inputs per target.
    #[arg(long, default_value_t = 20_000)]
    iterations: u64,
    /// Seed of the generator (the same seed replays the same inputs).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// At most this long per target [s] (the iterations are the other bound).
    #[arg(long)]
    seconds: Option<f64>,
    /// Where failing inputs are written.
    #[arg(long, default_value = "fuzz-crashes")]
    out: PathBuf,
    /// A folder of scenario files to seed the config target with (besides the built-in ones).
    #[arg(long)]
    scenarios: Option<PathBuf>,
}

const MS: u64 = 1_000_000;
const TARGETS: [&str; 8] = ["decoder", "link", "server", "guard", "collision", "config", "csv", "mission"];

/// Bytes a robot or a client could send: the seeds the mutations start from.
fn packet_seeds() -> Vec<Vec<u8>> {
    let mut v: Vec<Vec<u8>> = vec![];
    for id in [0u8, 1, 2] {
        v.push(command::bare(id).bytes().to_vec());
    }
    for (id, arg) in [
        (4u8, 1),
        (11, 300),
        (11, -300),
        (21, -20),
        (18, 2000),
        (12, 90),
        (8, 500),
        (5, 100),
        (6, -1000),
        (13, -45),
        (22, 30),
        (23, -100),
        (9, 40),
        (40, 2),
        (28, 1),
        (29, 0),
        (55, 0),
        (7, 0),
    ] {
        v.push(command::int(id, arg).bytes().to_vec());
    }
    v.push(command::string(42, b"hi").unwrap().bytes().to_vec());
    v.push(command::vel2(10, -5).bytes().to_vec());
    v.push(Sip::default().encode().unwrap().bytes().to_vec());
    v.push(ServerConfig::p3dx("fuzz", "p3dx-sh").config.encode().unwrap().bytes().to_vec());
    v.push(vec![0xFA, 0xFB, 0xF9]);
    v
}

/// The shipped scenarios, built into the binary: an installed `fuzz` needs no source tree.
const SCENARIOS: [&str; 4] = [
    include_str!("../../../scenarios/author-eight.toml"),
    include_str!("../../../scenarios/paper-circle.toml"),
    include_str!("../../../scenarios/paper-eight-load.toml"),
    include_str!("../../../scenarios/robustness.toml"),
];

fn text_seeds(kind: &str, extra: Option<&std::path::Path>) -> Vec<Vec<u8>> {
    match kind {
        "config" => {
            let mut v: Vec<Vec<u8>> = SCENARIOS.iter().map(|s| s.as_bytes().to_vec()).collect();
            if let Some(dir) = extra {
                for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
                    if e.path().extension().is_some_and(|x| x == "toml") {
                        v.extend(std::fs::read(e.path()).ok());
                    }
                }
            }
            v
        }
        "mission" => vec![
            b"name = \"sq\"\n[path]\nwaypoints = [[1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]\n".to_vec(),
            b"frame = \"absolute\"\n[goto]\nx = 2.0\ny = -1.0\nheading = 1.5\n".to_vec(),
            b"[trajectory]\nkind = \"eight\"\nradius = 1.0\nomega = 0.25\n".to_vec(),
            b"[timed]\npoints = [[0.0, 0.0, 0.0], [2.0, 0.5, 0.2], [4.0, 1.0, 0.1]]\n".to_vec(),
            b"queue = true\n[hold]\nduration_s = 3.0\n".to_vec(),
        ],
        _ => vec![
            b"t,x,y\n0,0,0\n1,0.5,0.2\n2,1.0,0.8\n4,2.0,1.0\n".to_vec(),
            b"# comment\n0,0,0\n0.5,1e-3,2\n10,3,-4\n".to_vec(),
        ],
    }
}

const INTERESTING_BYTES: [u8; 10] = [0x00, 0xFF, 0xFA, 0xFB, 0xF9, 0xC8, 0x02, 0x03, 0x7F, 0x80];
const INTERESTING_TEXT: [&str; 12] =
    ["1e308", "-1e308", "nan", "inf", "-inf", "5e-324", "0", "-0", "18446744073709551615", "-1", "1e-300", "\"\""];

/// One to four mutations of a seed (with a splice from another seed now and then).
fn mutate(rng: &mut Pcg64Mcg, seeds: &[Vec<u8>], text: bool) -> Vec<u8> {
    let mut v = seeds[rng.random_range(0..seeds.len())].clone();
    if rng.random_bool(0.2) {
        let other = &seeds[rng.random_range(0..seeds.len())];
        v.extend_from_slice(other);
    }
    for _ in 0..rng.random_range(1..=4) {
        let len = v.len();
        match rng.random_range(0..8) {
            0 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] ^= 1 << rng.random_range(0..8);
            }
            1 if len > 0 => {
                let i = rng.random_range(0..len);
                v[i] = if text { b"0123456789.-e,= \n[]"[rng.random_range(0..19)] } else { rng.random() };
            }
            2 => {
                let i = rng.random_range(0..=len);
                let n = rng.random_range(1..=8);
                let junk: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                v.splice(i..i, junk);
            }
            3 if len > 1 => {
                let a = rng.random_range(0..len);
                let b = rng.random_range(a..len.min(a + 32));
                v.drain(a..b);
            }
            4 if len > 1 => {
                let a = rng.random_range(0..len);
                let b = rng.random_range(a..len.min(a + 64));
                let chunk = v[a..b].to_vec();
                let at = rng.random_range(0..=v.len());
                v.splice(at..at, chunk);
            }
            5 if text => {
                // replace a number-looking token with an interesting one
                let s = String::from_utf8_lossy(&v).to_string();
                let spots: Vec<usize> = s.match_indices(|c: char| c.is_ascii_digit()).map(|(i, _)| i).collect();
                if let Some(&i) = spots.get(rng.random_range(0..spots.len().max(1))) {
                    let end = s[i..]
                        .find(|c: char| !(c.is_ascii_alphanumeric() || c == '.' || c == '-'))
                        .map_or(s.len(), |e| i + e);
                    let word = INTERESTING_TEXT[rng.random_range(0..INTERESTING_TEXT.len())];
                    v = format!("{}{word}{}", &s[..i], &s[end..]).into_bytes();
                }
            }
            5 | 6 => {
                let i = rng.random_range(0..=len);
                v.insert(i, INTERESTING_BYTES[rng.random_range(0..INTERESTING_BYTES.len())]);
            }
            _ if len > 0 => v.truncate(rng.random_range(0..len)),
            _ => {}
        }
    }
    v
}

/// Feeds `input` in random chunks at advancing times, then checks recovery: ten clean SYNC0
/// packets at 100 ms spacing (1 s of clean bytes) must not all be lost.
fn decoder(input: &[u8], rng: &mut Pcg64Mcg) -> Result<(), String> {
    for max in [None, Some(aria_protocol::packet::MAX_SEND_COUNT)] {
        let mut d = max.map_or_else(Decoder::new, Decoder::with_max_count);
        let mut t = 0u64;
        let mut rest = input;
        while !rest.is_empty() {
            let n = rng.random_range(1..=rest.len().min(64));
            d.feed_at(t, &rest[..n], |_| {});
            rest = &rest[n..];
            t += rng.random_range(0..20) * MS;
        }
        let good = Packet::new(0x32, &[1, 2, 3]).unwrap();
        let mut got = 0;
        for _ in 0..10 {
            t += 100 * MS;
            d.feed_at(t, good.bytes(), |p| got += (*p == good) as u32);
        }
        if got < 9 {
            return Err(format!("{got} of 10 clean packets recovered from 1 s after the input (max COUNT {max:?})"));
        }
    }
    Ok(())
}

fn link(input: &[u8], rng: &mut Pcg64Mcg) -> Result<(), String> {
    let mut l = Link::new(LinkConfig::default());
    let mut t = 0u64;
    l.start(t);
    let mut rest = input;
    for _ in 0..200 {
        if rest.is_empty() {
            break;
        }
        let n = rng.random_range(1..=rest.len().min(48));
        l.handle_input(t, &rest[..n]);
        rest = &rest[n..];
        t += rng.random_range(0..300) * MS;
        if l.poll_timeout().is_some_and(|d| t >= d) {
            l.handle_timeout(t);
        }
        if rng.random_bool(0.1) {
            l.set_velocity(t, rng.random_range(-3000..3000), rng.random_range(-500..500));
        }
        while l.poll_transmit().is_some() {}
        while l.poll_event().is_some() {}
    }
    Ok(())
}

fn server(input: &[u8], rng: &mut Pcg64Mcg) -> Result<(), String> {
    let top = ServerConfig::p3dx("fuzz", "p3dx-sh").config;
    let mut s = Server::new(ServerConfig::p3dx("fuzz", "p3dx-sh"));
    let mut t = 0u64;
    // half the inputs meet an open session with the motors on, so that the commands reach the
    // motion control
    if rng.random_bool(0.5) {
        for p in [command::bare(0), command::bare(1), command::bare(2), command::bare(1), command::int(4, 1)] {
            s.handle_input(t, p.bytes());
        }
    }
    let mut rest = input;
    let specials = [0.0, 1e20, -1e20, f64::INFINITY, f64::NAN, f64::MAX, 5e-324];
    for _ in 0..200 {
        if rest.is_empty() {
            break;
        }
        let n = rng.random_range(1..=rest.len().min(48));
        s.handle_input(t, &rest[..n]);
        rest = &rest[n..];
        t += rng.random_range(0..300) * MS;
        s.handle_timeout(t);
        let pick = |rng: &mut Pcg64Mcg| {
            if rng.random_bool(0.2) {
                specials[rng.random_range(0..specials.len())]
            } else {
                rng.random_range(-5.0..5.0)
            }
        };
        let (pose, vel) = ((pick(rng), pick(rng), pick(rng)), (pick(rng), pick(rng)));
        let (u, w) = s.servo(t, pose, vel);
        s.sip(pose, vel);
        let (cu, cw) = s.commanded();
        if !(u.is_finite() && w.is_finite() && cu.is_finite() && cw.is_finite()) {
            return Err(format!("non-finite wheel setpoint ({u}, {w}) or command ({cu}, {cw})"));
        }
        // a lowered SETV is reached along the deceleration; the robot's TOP is never exceeded
        let (top_u, top_w) = (top.trans_vel_top as f64 / 1000.0, (top.rot_vel_top as f64).to_radians());
        if u.abs() > top_u + 1e-9 || w.abs() > top_w + 1e-9 {
            return Err(format!("wheel setpoint ({u}, {w}) beyond the TOP ({top_u}, {top_w})"));
        }
        while s.poll_transmit().is_some() {}
        while s.poll_event().is_some() {}
    }
    Ok(())
}

fn guard(input: &[u8], _rng: &mut Pcg64Mcg) -> Result<(), String> {
    let lim = Limits { u_max: 0.75, w_max: 1.745, du_max: 0.3, dw_max: 1.745 };
    let mut g = CommandGuard::new(lim, 250 * MS);
    let f = |b: &[u8]| f64::from_le_bytes(b.try_into().unwrap());
    let u = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap());
    for c in input.chunks_exact(40) {
        let (now, ur, wr, answers, current) = (u(&c[0..8]), f(&c[8..16]), f(&c[16..24]), u(&c[24..32]), u(&c[32..40]));
        if let Verdict::Send(a, b) = g.command(now, ur, wr, answers, current) {
            if !(a.is_finite() && b.is_finite() && a.abs() <= lim.u_max && b.abs() <= lim.w_max) {
                return Err(format!("setpoint ({a}, {b}) for ({ur}, {wr})"));
            }
        }
        let _ = g.check(now);
        let _ = g.deadline();
    }
    Ok(())
}

fn guard_input(rng: &mut Pcg64Mcg) -> Vec<u8> {
    let specials = [0.0, -0.0, 0.5, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, 1e308, 5e-324];
    let seqs = [0u64, 1, 2, u64::MAX, u64::MAX - 1, 1 << 63];
    let mut v = vec![];
    let mut now = 0u64;
    for _ in 0..rng.random_range(1..50) {
        now = if rng.random_bool(0.05) { rng.random() } else { now.saturating_add(rng.random_range(0..400) * MS) };
        let fl = |rng: &mut Pcg64Mcg| {
            if rng.random_bool(0.3) {
                specials[rng.random_range(0..specials.len())]
            } else {
                rng.random_range(-3.0..3.0)
            }
        };
        let sq = |rng: &mut Pcg64Mcg| {
            if rng.random_bool(0.3) {
                seqs[rng.random_range(0..seqs.len())]
            } else {
                rng.random_range(0..100)
            }
        };
        let (a, b, c, d) = (fl(rng), fl(rng), sq(rng), sq(rng));
        for x in [now.to_le_bytes(), a.to_le_bytes(), b.to_le_bytes(), c.to_le_bytes(), d.to_le_bytes()] {
            v.extend_from_slice(&x);
        }
    }
    v
}

/// The collision guard on what the outside gives it: random readings (any disc index, status,
/// range, read time, bumper bits), odometry (NaN, jumps, epochs) and commands. It never panics,
/// never makes a command faster or reverses it, and its output is finite for finite input.
fn collision(input: &[u8], _rng: &mut Pcg64Mcg) -> Result<(), String> {
    use shared_types::collision_guard::{CollisionGuard, GuardRules};
    use shared_types::{RangeReading, Ranges};
    let rules = GuardRules::new(&Default::default(), shared_types::sonar::SonarLayout::p3dx(), 0.1);
    let mut g = CollisionGuard::new(rules);
    let f = |b: &[u8]| f64::from_le_bytes(b.try_into().unwrap());
    let u = |b: &[u8]| u64::from_le_bytes(b.try_into().unwrap());
    for c in input.chunks_exact(40) {
        let (now, a, b, k) = (u(&c[0..8]), f(&c[8..16]), f(&c[16..24]), u(&c[24..32]));
        let x = f(&c[32..40]);
        match k % 3 {
            0 => g.observe_odometry(now, (k >> 8) as u32 % 3, a, b, x, a - b),
            1 => {
                let mut r = Ranges { timestamp_ns: now, stall_bumpers: (k >> 32) as u32, ..Default::default() };
                for i in 0..((k >> 8) % 40) {
                    let disc = ((k >> 16).wrapping_add(i * 7) % 256) as u32;
                    let status = ((k >> 24).wrapping_add(i) % 4) as u32;
                    let range_m = if i % 2 == 0 { a } else { b };
                    r.push(RangeReading {
                        read_ns: now.wrapping_sub(i * 1_000_000),
                        range_m,
                        disc,
                        status,
                        ..Default::default()
                    });
                }
                g.observe_ranges(&r);
            }
            _ => {
                if !(a.is_finite() && b.is_finite()) {
                    continue; // the command check makes those a stop first
                }
                let (uo, wo) = g.limit(now, a, b);
                if !(uo.is_finite() && wo.is_finite()) {
                    return Err(format!("({a}, {b}) became ({uo}, {wo})"));
                }
                if uo.abs() > a.abs() || uo * a < 0.0 || wo.abs() > b.abs() || wo * b < 0.0 {
                    return Err(format!("({a}, {b}) became ({uo}, {wo}): faster or reversed"));
                }
            }
        }
    }
    Ok(())
}

fn config(input: &[u8], _rng: &mut Pcg64Mcg) -> Result<(), String> {
    let text = String::from_utf8_lossy(input);
    let Ok(s) = Scenario::from_toml_str(&text, "fuzz.toml") else { return Ok(()) };
    let dir = PathBuf::from(".");
    for run in s.resolved_runs() {
        let Ok(mut ctl) = controller::Controller::new(&run.controller, &run.trajectory, &dir) else { continue };
        let mut plant = plant_sim::Plant::new(&run.plant, run.controller.a).map_err(|e| e.to_string())?;
        for k in 0..20u64 {
            let now = k * (s.control_period_s * 1e9) as u64;
            let st = plant.measure(now);
            let c = ctl.step(now, &st);
            if ![st.x, st.y, st.u, st.w, c.u_ref, c.w_ref].iter().all(|v| v.is_finite()) {
                return Err(format!("step {k} of run {}: state {st:?} command {c:?}", run.name));
            }
            plant.step(s.control_period_s, &c);
        }
    }
    Ok(())
}

fn csv(input: &[u8], rng: &mut Pcg64Mcg) -> Result<(), String> {
    let text = String::from_utf8_lossy(input);
    let Ok(p) = controller::trajectory::CsvPath::parse(&text, std::path::Path::new("fuzz.csv")) else { return Ok(()) };
    for t in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -1e300, 1e300, rng.random_range(-10.0..20.0)] {
        let r = p.sample(t);
        if ![r.pos.x, r.pos.y, r.vel.x, r.vel.y, r.acc.x, r.acc.y].iter().all(|v| v.is_finite()) {
            return Err(format!("sample({t}) = {r:?}"));
        }
    }
    Ok(())
}

/// A mission request from the input: a TOML mission (when it parses), or the raw bytes as the
/// request's payload; the controller answers it while tracking, and its commands stay finite.
fn mission(input: &[u8], rng: &mut Pcg64Mcg) -> Result<(), String> {
    use shared_types::mission::{op, MissionRequest, MissionSpec, MISSION_BYTES};
    let s = Scenario::default();
    let mut ctl = controller::Controller::new(&s.controller, &s.trajectory, std::path::Path::new("."))
        .map_err(|e| e.to_string())?;
    let mut plant = plant_sim::Plant::new(&s.plant, s.controller.a).map_err(|e| e.to_string())?;
    let mut req = MissionRequest::simple(1, op::SEND);
    match toml::from_str::<MissionSpec>(&String::from_utf8_lossy(input)) {
        Ok(spec) if rng.random_bool(0.7) => match MissionRequest::send(1, &spec) {
            Ok(r) => req = r,
            Err(_) => return Ok(()),
        },
        _ => {
            let n = input.len().min(MISSION_BYTES);
            req.bytes[..n].copy_from_slice(&input[..n]);
            req.len = if rng.random_bool(0.1) { rng.random() } else { n as u32 };
        }
    }
    for k in 0..24u64 {
        let now = k * 100 * MS;
        let st = plant.measure(now);
        if k == 3 || (k > 3 && rng.random_bool(0.05)) {
            let mut r = req;
            if k > 3 {
                r.op = [op::PAUSE, op::RESUME, op::CANCEL, op::STATUS, op::SEND, rng.random()][rng.random_range(0..6)];
            }
            let reply = ctl.handle_request(&r);
            if reply.reason.as_str().len() > shared_types::mission::TEXT_BYTES {
                return Err("an overlong reason".into());
            }
        }
        let c = ctl.step(now, &st);
        if !(c.u_ref.is_finite() && c.w_ref.is_finite()) {
            return Err(format!("step {k}: command {c:?}"));
        }
        let _ = ctl.mission_status(now);
        let _ = ctl.take_mission_record(now);
        plant.step(0.1, &c);
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let targets: Vec<String> =
        if cli.targets.is_empty() { TARGETS.iter().map(|s| s.to_string()).collect() } else { cli.targets.clone() };
    std::panic::set_hook(Box::new(|info| eprintln!("  panic: {info}")));
    let crashes = cli.out.clone();
    let mut failures = 0u64;
    for target in &targets {
        let mut rng = Pcg64Mcg::seed_from_u64(cli.seed);
        let seeds = match target.as_str() {
            "decoder" | "link" | "server" => packet_seeds(),
            "config" | "csv" | "mission" => text_seeds(target, cli.scenarios.as_deref()),
            "guard" | "collision" => vec![],
            other => {
                eprintln!("fuzz: error: unknown target `{other}`: use {}", TARGETS.join(", "));
                return std::process::ExitCode::from(2);
            }
        };
        let run: fn(&[u8], &mut Pcg64Mcg) -> Result<(), String> = match target.as_str() {
            "decoder" => decoder,
            "link" => link,
            "server" => server,
            "guard" => guard,
            "collision" => collision,
            "config" => config,
            "mission" => mission,
            _ => csv,
        };
        let started = std::time::Instant::now();
        let mut bad = 0u64;
        let mut done = 0u64;
        for i in 0..cli.iterations {
            if cli.seconds.is_some_and(|s| i % 256 == 0 && started.elapsed().as_secs_f64() > s) {
                break;
            }
            done += 1;
            let input = match target.as_str() {
                "guard" | "collision" => guard_input(&mut rng),
                "config" | "csv" | "mission" => mutate(&mut rng, &seeds, true),
                _ => mutate(&mut rng, &seeds, false),
            };
            let mut local = Pcg64Mcg::seed_from_u64(cli.seed ^ i);
            let outcome = catch_unwind(AssertUnwindSafe(|| run(&input, &mut local)));
            let why = match outcome {
                Ok(Ok(())) => continue,
                Ok(Err(e)) => e,
                Err(_) => "panicked".to_string(),
            };
            bad += 1;
            let _ = std::fs::create_dir_all(&crashes);
            let file = crashes.join(format!("{target}-seed{}-{i}.bin", cli.seed));
            let _ = std::fs::write(&file, &input);
            eprintln!("fuzz {target}: input {i} failed: {why} (saved in {})", file.display());
            if bad >= 10 {
                break;
            }
        }
        println!(
            "fuzz {target}: {done} inputs (seed {}), {bad} failed, {:.1} s",
            cli.seed,
            started.elapsed().as_secs_f64()
        );
        failures += bad;
    }
    if failures > 0 {
        std::process::ExitCode::from(1)
    } else {
        std::process::ExitCode::SUCCESS
    }
}
