//! The commands that need no network: `simulate`, `plan`, `check` (and `merge`, in
//! `merge.rs`).

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use shared::control::graph::ShipId;
use shared::run::scenario::{MapSpec, Scenario};
use shared::run::sim::simulate_observed;
use shared::run::world::World;

use crate::sink::Sink;
use shoal_view as products;

use crate::cli::{Command, FaultArgs};
use crate::files;

pub fn run(command: Command) -> Result<()> {
    match command {
        Command::Simulate {
            scenario,
            out,
            faults,
            no_plots,
        } => simulate_cmd(&scenario, &out, &faults, !no_plots),
        Command::Plan {
            scenario,
            out,
            no_plots,
        } => plan_cmd(&scenario, &out, !no_plots),
        Command::Check { scenario } => check_cmd(&scenario),
        Command::Chart {
            chart,
            bbox,
            resolution,
            from,
            to,
            out,
        } => crate::chart::chart_cmd(&chart, &bbox, resolution, from.zip(to), &out),
        Command::Merge {
            records,
            out,
            scenario,
            no_plots,
        } => crate::merge::merge_cmd(&records, &out, scenario.as_deref(), !no_plots),
        Command::Secrets {
            scenario,
            out,
            hosts,
            coordinator,
            run,
            prefix,
        } => secrets_cmd(&scenario, &out, &hosts, &coordinator, run, &prefix),
        Command::Generate {
            ships,
            shape,
            map,
            graph,
            degree,
            size,
            seed,
            name,
            out,
        } => {
            let name = name.unwrap_or_else(|| default_name(map, ships, shape, seed));
            let req = crate::generate::Request {
                ships,
                shape,
                map,
                graph,
                degree,
                size,
                name,
                seed,
            };
            generate_cmd(&req, &out)
        }
        Command::Compose {
            scenario,
            image,
            secure,
            secrets,
            clock,
            time_warp,
        } => compose_cmd(
            &scenario,
            image.as_deref(),
            secure,
            &secrets,
            clock,
            time_warp,
        ),
        Command::Run(_)
        | Command::Router { .. }
        | Command::Fault { .. }
        | Command::View { .. }
        | Command::Sweep(_) => {
            unreachable!("main dispatches the network commands")
        }
    }
}

/// `generate`'s default scenario name: map, fleet size and shape, as in `channel-10-v`,
/// and the seed where land is drawn from it, as in `islands-20-v-seed3`.
fn default_name(
    map: crate::generate::MapKind,
    ships: usize,
    shape: crate::generate::Shape,
    seed: u64,
) -> String {
    let lower = |v: String| v.to_lowercase();
    let name = format!(
        "{}-{ships}-{}",
        lower(format!("{map:?}")),
        lower(format!("{shape:?}"))
    );
    if map.is_drawn() {
        format!("{name}-seed{seed}")
    } else {
        name
    }
}

/// `coordinator generate`: write the scenario `req` asks for to `out`.
fn generate_cmd(req: &crate::generate::Request, out: &Path) -> Result<()> {
    let text = crate::generate::generate(req)?;
    std::fs::write(out, text).with_context(|| format!("cannot write {}", out.display()))?;
    shoal_io::say!("coordinator: wrote {} ({} ships)", out.display(), req.ships);
    Ok(())
}

/// `coordinator compose`: print the compose file of `scenario`, with `run`'s clock
/// arguments.
fn compose_cmd(
    scenario: &Path,
    image: Option<&str>,
    secure: bool,
    secrets: &str,
    clock: crate::cli::ClockArg,
    time_warp: f64,
) -> Result<()> {
    let mut clock_args = vec!["--clock".to_string(), clock.name().to_string()];
    if clock == crate::cli::ClockArg::Realtime {
        clock_args.extend(["--time-warp".into(), time_warp.to_string()]);
    }
    let text = crate::compose::compose(&crate::compose::Request {
        scenario,
        image,
        secure,
        secrets,
        clock: &clock_args,
    })?;
    print!("{text}");
    Ok(())
}

/// Load, validate and set up a scenario: the one place its positions meet the map.
fn prepare(path: &Path, faults: &FaultArgs) -> Result<(Scenario, World)> {
    let mut loaded = files::load_with(path, &faults.set)?;
    faults.apply(&mut loaded.scenario)?;
    let world = World::prepare(&loaded.scenario, loaded.map)
        .with_context(|| format!("invalid scenario {}", path.display()))?;
    files::say_plan(&world);
    Ok((loaded.scenario, world))
}

fn simulate_cmd(path: &Path, out: &Path, faults: &FaultArgs, plots: bool) -> Result<()> {
    let started = Instant::now();
    let (s, world) = prepare(path, faults)?;
    write_simulation(out, &s, &world, plots, started, true)
}

/// Simulate `s` on `world` and write the run to `out`, as `simulate` does (`sweep
/// --keep-runs` too); `started` is when the command began, for the summary's wall time;
/// with `say`, the summary table is printed.
pub fn write_simulation(
    out: &Path,
    s: &Scenario,
    world: &World,
    plots: bool,
    started: Instant,
    say: bool,
) -> Result<()> {
    files::out_dir(out)?;
    files::write_path_csv(out, s, world)?;
    let mut sink = Sink::start(out, s, world)?;
    let mut summary = simulate_observed(s, world, &mut sink);
    // The plots are drawn while the writers finish; the writers are waited for whatever
    // happens here (their files are complete or their error is told).
    let (data, events, links, writers) = sink.close();
    let rest = (|| {
        crate::geo::write_tracks(out, s, world, &data)?;
        crate::geo::write_mission(out, s, world)?;
        for (name, text) in [("events.jsonl", &events), ("links.csv", &links)] {
            let p = out.join(name);
            std::fs::write(&p, text).with_context(|| format!("cannot write {}", p.display()))?;
        }
        match plots {
            true => products::plots::write_all(out, s, world, &data),
            false => Ok(Vec::new()),
        }
    })();
    let mcap = writers.wait();
    let mut written = vec![mcap?];
    written.extend(rest?);
    if s.map.georef().is_some() {
        written.extend([out.join("tracks.geojson"), out.join("mission.waypoints")]);
    }
    summary.wall_time_s = started.elapsed().as_secs_f64();
    files::write_json(out.join("summary.json"), &summary)?;
    if say {
        for line in products::table::summary(&s.name, &summary, None, out, &written).lines() {
            shoal_io::logging::say(line);
        }
    }
    Ok(())
}

fn plan_cmd(path: &Path, out: &Path, plots: bool) -> Result<()> {
    let (s, world) = prepare(path, &FaultArgs::default())?;
    files::out_dir(out)?;
    files::write_path_csv(out, &s, &world)?;
    crate::geo::write_mission(out, &s, &world)?;
    for (name, pts) in [
        ("raw_path.csv", &world.path.raw),
        ("waypoints.csv", &world.path.waypoints),
    ] {
        let geo = crate::geo::columns(&s);
        let mut text = String::from(if geo.is_some() {
            "x,y,lat,lon\n"
        } else {
            "x,y\n"
        });
        for p in pts.iter() {
            let _ = write!(text, "{:?},{:?}", p.x, p.y);
            if let Some(geo) = &geo {
                geo(&mut text, *p);
            }
            text.push('\n');
        }
        std::fs::write(out.join(name), text)
            .with_context(|| format!("cannot write {}", out.join(name).display()))?;
    }
    let f = &world.fields;
    let (rows, cols) = (f.rows(), f.cols());
    let goal = s.leader.goal;
    // The two exports are independent and each as big as the map: one thread each.
    std::thread::scope(|scope| {
        let distance = scope.spawn(|| {
            files::write_npy(out.join("distance.npy"), rows, cols, |r, c| {
                f.distance_at(r, c)
            })
        });
        let potential = files::write_npy(out.join("potential.npy"), rows, cols, |r, c| {
            f.potential_at(&world.map, goal, r, c)
        });
        let distance = distance
            .join()
            .map_err(|_| anyhow::anyhow!("the distance.npy writer panicked"))?;
        distance.and(potential)
    })?;
    if plots {
        products::plots::render(
            &products::plots::Field::new(&s, &world),
            &out.join("field.png"),
            None,
        )?;
    }
    shoal_io::say!(
        "{}: path of {:.1} m ({} waypoints, {} descent steps), {:.1} s at {} m/s -> {}",
        s.name,
        world.path.timed.length(),
        world.path.waypoints.len(),
        world.path.raw.len(),
        world.path.timed.duration(),
        s.leader.speed,
        out.display()
    );
    Ok(())
}

fn check_cmd(path: &Path) -> Result<()> {
    let (s, world) = prepare(path, &FaultArgs::default())?;
    let (s, map) = (&s, &world.map);
    let (w, h) = map.size();
    println!(
        "scenario {:?}: dt {} s, max_steps {}, seed {}",
        s.name, s.dt, s.max_steps, s.seed
    );
    match &s.map {
        MapSpec::Image { path: p, .. } => println!("map: image {p}"),
        MapSpec::Chart { path: p, bbox, .. } => {
            let scale = s.map.georef().map_or(0.0, |g| g.scale_error());
            println!(
                "map: chart {p}, bbox [{}, {}, {}, {}] (lon/lat), transverse Mercator \
                 centred on it, scale error at most {:.1e}",
                bbox.west, bbox.south, bbox.east, bbox.north, scale
            )
        }
        MapSpec::Obstacles { obstacles, .. } => {
            println!("map: {} vector obstacles", obstacles.len())
        }
    }
    println!(
        "  {} x {} cells at {} m/cell = {} m x {} m, {:.1}% land",
        map.cols(),
        map.rows(),
        map.resolution(),
        w,
        h,
        100.0 * map.land_cells() as f64 / (map.rows() * map.cols()) as f64
    );
    println!(
        "leader: ship {}, start ({}, {}), goal ({}, {}), {} m/s, goal tolerance {} m",
        s.leader_id(),
        s.leader.start.x,
        s.leader.start.y,
        s.leader.goal.x,
        s.leader.goal.y,
        s.leader.speed,
        s.leader.goal_tolerance
    );
    let f = &s.formation;
    println!(
        "formation: normal {:?}, safe {:?}, shapes {:?}; adaptive {}, gain {}, max deviation rate {} m/s, gamma {}, max speed {} m/s",
        f.normal, f.safe, f.shapes, f.adapt.adaptive, f.adapt.gain, f.adapt.max_rate, f.gamma, f.max_speed
    );
    let g = &f.graph;
    println!(
        "graph: {} followers + leader, spanning tree rooted at the leader: yes",
        g.followers()
    );
    print_followers(s);
    println!("ok");
    Ok(())
}

/// One line per follower: its start, whom it hears with which weight, its eta and shapes.
fn print_followers(s: &Scenario) {
    let g = &s.formation.graph;
    for (i, fol) in s.followers.iter().enumerate() {
        let id = i as ShipId + 1;
        let links: Vec<String> = g
            .in_links(id)
            .iter()
            .map(|(j, a)| {
                if *j == s.leader_id() {
                    format!("leader({a})")
                } else {
                    format!("{j}({a})")
                }
            })
            .collect();
        let shapes: Vec<String> = fol
            .shapes
            .iter()
            .map(|(n, d)| format!("{n}=({}, {})", d.x, d.y))
            .collect();
        println!(
            "  follower {id}: start ({}, {}), hears {}, eta {}; {}",
            fol.start.x,
            fol.start.y,
            links.join(" "),
            g.eta(id),
            shapes.join(" ")
        );
    }
}

/// `coordinator secrets`: the material of a secure fleet, made ahead of time.
fn secrets_cmd(
    scenario: &Path,
    out: &Path,
    hosts: &[String],
    coordinator: &[String],
    run: Option<String>,
    prefix: &str,
) -> Result<()> {
    let loaded = files::load(scenario)?;
    let s = loaded.scenario;
    let run = run.unwrap_or_else(|| s.name.clone());
    let keys = shared::protocol::keys::Keys::new(prefix, &run)
        .context("--run / --prefix (the run id defaults to the scenario name)")?;
    for h in hosts {
        let valid = !h.is_empty()
            && (h.parse::<std::net::IpAddr>().is_ok()
                || h.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '.'));
        if !valid {
            anyhow::bail!("--host {h:?}: not a host name or an IP address");
        }
    }
    let coordinator = if coordinator.is_empty() {
        let first = &hosts[0];
        let host = if first.contains(':') {
            format!("[{first}]")
        } else {
            first.clone()
        };
        vec![format!("tls/{host}:7447")]
    } else {
        crate::secure::as_tls(coordinator)?
    };
    let req = crate::secure::Request {
        s: &s,
        keys: &keys,
        hosts,
        coordinator: &coordinator,
    };
    let secrets = crate::secure::write(out, &req)?;
    shoal_io::say!(
        "coordinator: identities of run {run:?} ({} ships, the coordinator, an observer) in {}; \
         ships connect to {}",
        secrets.ships.len(),
        secrets.dir.display(),
        coordinator.join(", ")
    );
    Ok(())
}
