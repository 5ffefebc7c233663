//! File input and output of the coordinator: scenario and map loading, CSV, JSON and
//! NumPy `.npy` writers.

use std::fs::{self, File};
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use shared::geometry::map::GridMap;
use shared::run::scenario::{MapSpec, Scenario};
use shared::run::world::World;

/// A scenario with its map, loaded from disk.
pub struct Loaded {
    pub scenario: Scenario,
    pub map: GridMap,
}

/// Read and validate a scenario file and build its map (reading the image next to it).
/// The positions are checked against the map once, by `World::prepare`.
pub fn load(path: &Path) -> Result<Loaded> {
    let text = fs::read_to_string(path)
        .with_context(|| format!("cannot read scenario file {}", path.display()))?;
    let mut scenario =
        Scenario::parse(&text).with_context(|| format!("invalid scenario {}", path.display()))?;
    load_current(path, &mut scenario)?;
    let image = match &scenario.map {
        MapSpec::Image { path: rel, .. } => {
            let full = resolve(path, rel);
            Some(fs::read(&full).with_context(|| {
                format!(
                    "invalid scenario {}: map.image: cannot read {}",
                    path.display(),
                    full.display()
                )
            })?)
        }
        MapSpec::Obstacles { .. } => None,
    };
    let map = scenario
        .build_map(image.as_deref())
        .with_context(|| format!("invalid scenario {}", path.display()))?;
    Ok(Loaded { scenario, map })
}

/// Read `[environment] current_file`, next to the scenario file, into the scenario.
pub fn load_current(path: &Path, scenario: &mut Scenario) -> Result<()> {
    let Some(rel) = scenario.current_file.clone() else {
        return Ok(());
    };
    let full = resolve(path, &rel);
    let text = fs::read_to_string(&full).with_context(|| {
        format!(
            "invalid scenario {}: environment.current_file: cannot read {}",
            path.display(),
            full.display()
        )
    })?;
    scenario
        .set_current_csv(&text)
        .with_context(|| format!("invalid scenario {} ({})", path.display(), full.display()))
}

/// A path in the scenario file, relative to the file's directory.
pub fn resolve(scenario: &Path, rel: &str) -> PathBuf {
    scenario.parent().unwrap_or(Path::new(".")).join(rel)
}

/// Create the output directory.
pub fn out_dir(dir: &Path) -> Result<()> {
    fs::create_dir_all(dir)
        .with_context(|| format!("cannot create output directory {}", dir.display()))
}

/// A buffered output file that names itself in errors.
pub struct Output {
    path: PathBuf,
    w: BufWriter<File>,
}

impl Output {
    pub fn create(path: PathBuf) -> Result<Self> {
        let f = File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok(Self {
            path,
            w: BufWriter::with_capacity(1 << 16, f),
        })
    }
    pub fn write(&mut self, s: &str) -> Result<()> {
        self.w
            .write_all(s.as_bytes())
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
    pub fn flush(&mut self) -> Result<()> {
        self.w
            .flush()
            .with_context(|| format!("cannot write {}", self.path.display()))
    }
}

/// Write a JSON value, pretty-printed.
pub fn write_json(path: PathBuf, value: &impl serde::Serialize) -> Result<()> {
    let text = serde_json::to_string_pretty(value).context("serialising JSON")?;
    fs::write(&path, text + "\n").with_context(|| format!("cannot write {}", path.display()))
}

/// Write a `rows x cols` grid, cell (r, c) being `at(r, c)`, as a float32 `.npy` array of
/// shape [rows, cols] (image row order), streamed: a harbour map's 64 M cells never sit in
/// memory as a whole.
pub fn write_npy(
    path: PathBuf,
    rows: usize,
    cols: usize,
    at: impl Fn(usize, usize) -> f64,
) -> Result<()> {
    let mut header =
        format!("{{'descr': '<f4', 'fortran_order': False, 'shape': ({rows}, {cols}), }}");
    // Magic (6) + version (2) + length (2) + header + '\n' must be a multiple of 64.
    let total = 10 + header.len() + 1;
    header.push_str(&" ".repeat((64 - total % 64) % 64));
    header.push('\n');
    let write = || -> std::io::Result<()> {
        let mut out = BufWriter::new(File::create(&path)?);
        out.write_all(b"\x93NUMPY\x01\x00")?;
        out.write_all(&(header.len() as u16).to_le_bytes())?;
        out.write_all(header.as_bytes())?;
        let mut row = Vec::with_capacity(cols * 4);
        for r in 0..rows {
            row.clear();
            for c in 0..cols {
                row.extend_from_slice(&(at(r, c) as f32).to_le_bytes());
            }
            out.write_all(&row)?;
        }
        out.flush()
    };
    write().with_context(|| format!("cannot write {}", path.display()))
}

/// Say when the leader's path was not planned by the potential field it asked for.
pub fn say_plan(world: &shared::run::world::World) {
    if let Some(why) = &world.path.fallback {
        shoal_io::say!(
            "coordinator: the potential field could not plan the leader's path ({why}); \
             planned with the wavefront instead (planner.method = \"fm\", no local minima)"
        );
    }
}

/// `path.csv`: the leader's timed path at every step, `t,x,y,vx,vy`.
pub fn write_path_csv(out: &Path, s: &Scenario, world: &World) -> Result<()> {
    let timed = &world.path.timed;
    let mut text = String::from("t,x,y,vx,vy\n");
    let steps = (timed.duration() / s.dt).ceil() as u64 + 1;
    // One cursor along the path for every step, each position kept for the next step's
    // velocity: the same states as `leader_state` at each step on its own.
    let (mut cursor, mut before) = (0, None);
    for k in 0..=steps {
        let st = shared::control::ship::leader_state_after(
            s.leader_id(),
            timed,
            s.dt,
            k,
            before,
            &mut cursor,
        );
        before = Some(st.pos);
        for (i, v) in [st.t, st.pos.x, st.pos.y, st.vel.x, st.vel.y]
            .into_iter()
            .enumerate()
        {
            if i > 0 {
                text.push(',');
            }
            shared::protocol::decimal::push_f64(&mut text, v);
        }
        text.push('\n');
    }
    std::fs::write(out.join("path.csv"), text)
        .with_context(|| format!("cannot write {}", out.join("path.csv").display()))
}
