//! The `model-gen` command line: check specs, generate Rust from one, evaluate its dynamics
//! numerically at a state, or export it to MuJoCo. Thin on purpose: every subcommand is a call
//! into the library (`model_spec`, `model_gen::mechanics`, `eval`, `export`, `emit`), and every
//! failure is one clear message on stderr with a non-zero exit (1: the input is wrong or the
//! state is infeasible; 2: usage, or a feature not available yet).

use clap::{Parser, Subcommand, ValueEnum};
use model_gen::eval::{Acceleration, Evaluator};
use model_gen::mechanics::Model;
use std::collections::BTreeMap;
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Debug, Parser)]
#[command(
    name = "model-gen",
    version,
    about = "Linkage specs to kinematics and dynamics: check, generate, evaluate, export"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Validate specs and derive their mechanics; print every problem with file:line:col.
    Check {
        /// Spec files (TOML).
        #[arg(required = true, value_name = "SPEC")]
        specs: Vec<PathBuf>,
    },
    /// Generate the Rust module of a spec (to stdout, or FILE, rewritten only when it changes).
    Generate {
        /// The spec file (TOML).
        spec: PathBuf,
        /// Write here instead of stdout.
        #[arg(short, long, value_name = "FILE")]
        output: Option<PathBuf>,
        /// The floating-point type of the generated code (default: the spec's
        /// `[model] precision`, else f64).
        #[arg(long, value_enum)]
        precision: Option<PrecisionArg>,
    },
    /// Evaluate the reduced dynamics at a state, straight from the symbolic model.
    Eval(EvalArgs),
    /// Export the mechanism to another tool's format.
    Export {
        /// The spec file (TOML).
        spec: PathBuf,
        /// The output format.
        #[arg(long, value_enum, default_value_t = ExportFormat::Mjcf)]
        format: ExportFormat,
        /// Write here instead of stdout.
        #[arg(short, long, value_name = "FILE")]
        output: Option<PathBuf>,
        /// Override a parameter's default (repeatable).
        #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
        params: Vec<(String, f64)>,
    },
    /// Write the readable equations for audit: equations.md, equations.tex, mechanism.svg.
    Report {
        /// The spec file (TOML).
        spec: PathBuf,
        /// The directory to write into (created if missing; files rewritten only on change).
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
    },
    /// Time every function of the generated module (release build of a timing harness).
    Bench(BenchArgs),
    /// Import a URDF robot description as a spec (checked before it is written).
    Import {
        /// The URDF file.
        urdf: PathBuf,
        /// Write the spec here instead of stdout.
        #[arg(short, long, value_name = "FILE")]
        output: Option<PathBuf>,
        /// The model's name (default: the output's or the URDF's file stem).
        #[arg(long)]
        name: Option<String>,
    },
    /// Update every committed derived copy (golden modules, audit reports, snapshots) after a
    /// spec or the generator changed, by the tests that own them, in the release profile.
    Refresh,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ExportFormat {
    /// MuJoCo MJCF (XML).
    Mjcf,
}

/// Comma-separated numbers, e.g. `0.1,-0.3`.
#[derive(Debug, Clone)]
struct Numbers(Vec<f64>);

#[derive(Debug, clap::Args)]
struct EvalArgs {
    /// The spec file (TOML).
    spec: PathBuf,
    /// Actuated positions, comma-separated, in model order (default: the midpoints of the joint
    /// limits, or the nearest state where every loop closes).
    #[arg(long, value_name = "Q1,Q2,...", allow_hyphen_values = true, value_parser = parse_numbers)]
    q: Option<Numbers>,
    /// Actuated velocities (default: zero).
    #[arg(long, value_name = "QD1,QD2,...", allow_hyphen_values = true, value_parser = parse_numbers)]
    qd: Option<Numbers>,
    /// Actuated accelerations: also report the actuator forces tau = M qdd + h, the whole
    /// tree's acceleration and the closure forces lambda.
    #[arg(long, value_name = "QDD1,QDD2,...", allow_hyphen_values = true, value_parser = parse_numbers)]
    qdd: Option<Numbers>,
    /// Actuator forces: also report the accelerations qdd = M⁻¹ (tau − h) (forward dynamics),
    /// the whole tree's acceleration and the closure forces lambda.
    #[arg(long, value_name = "TAU1,TAU2,...", allow_hyphen_values = true, value_parser = parse_numbers, conflicts_with = "qdd")]
    tau: Option<Numbers>,
    /// Override a parameter's default (repeatable).
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
    params: Vec<(String, f64)>,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, clap::Args)]
struct BenchArgs {
    /// The spec file (TOML).
    spec: PathBuf,
    /// Print one JSON object: function name → median ns per call.
    #[arg(long)]
    json: bool,
    /// Override a parameter's default (repeatable): a runtime parameter is set in `Params`, a
    /// fixed one changes the spec before generation.
    #[arg(long = "param", value_name = "NAME=VALUE", value_parser = parse_param)]
    params: Vec<(String, f64)>,
    /// Random consistent states to time over.
    #[arg(long, hide = true, default_value_t = model_gen::bench::DEFAULT_STATES)]
    states: usize,
    /// Timed rounds after the warm-up.
    #[arg(long, hide = true, default_value_t = model_gen::bench::DEFAULT_ROUNDS)]
    rounds: usize,
}

fn parse_number(text: &str) -> Result<f64, String> {
    let t = text.trim();
    let v: f64 = t.parse().map_err(|_| format!("`{t}` is not a number"))?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(format!("`{t}` is not a finite number"))
    }
}

fn parse_numbers(text: &str) -> Result<Numbers, String> {
    if text.trim().is_empty() {
        return Ok(Numbers(Vec::new()));
    }
    text.split(',')
        .map(parse_number)
        .collect::<Result<_, _>>()
        .map(Numbers)
}

fn parse_param(text: &str) -> Result<(String, f64), String> {
    let (name, value) = text
        .split_once('=')
        .ok_or_else(|| format!("`{text}` is not NAME=VALUE"))?;
    let name = name.trim();
    if name.is_empty() {
        return Err(format!("`{text}` has no parameter name"));
    }
    Ok((name.to_string(), parse_number(value)?))
}

/// A failed subcommand: what to print, and the exit code.
#[derive(Debug)]
struct Failure {
    message: String,
    code: u8,
}

impl Failure {
    fn input(message: impl Into<String>) -> Failure {
        Failure {
            message: message.into(),
            code: 1,
        }
    }
}

fn main() -> ExitCode {
    std::panic::set_hook(Box::new(|info| {
        eprintln!("model-gen: internal error (a bug, please report it with the spec): {info}");
    }));
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Check { specs } => return check(&specs),
        Command::Generate {
            spec,
            output,
            precision,
        } => generate(&spec, output.as_deref(), precision),
        Command::Eval(args) => eval(&args),
        Command::Export {
            spec,
            format: ExportFormat::Mjcf,
            output,
            params,
        } => export_mjcf(&spec, output.as_deref(), &params),
        Command::Report { spec, out } => report(&spec, &out),
        Command::Bench(args) => bench(&args),
        Command::Import { urdf, output, name } => import(&urdf, output.as_deref(), name.as_deref()),
        Command::Refresh => {
            model_gen::refresh::run(&model_gen::refresh::workspace(), &mut |l| eprintln!("{l}"))
                .map_err(Failure::input)
        }
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(f) => {
            eprintln!("{}", f.message);
            ExitCode::from(f.code)
        }
    }
}

fn render(d: &model_spec::Diagnostics) -> String {
    if std::io::stderr().is_terminal() {
        d.render_styled()
    } else {
        d.render()
    }
}

/// [`Model::derive`], with [`Progress`] should it take long.
fn derive_showing_progress(
    path: &Path,
    linkage: &model_spec::Linkage,
) -> Result<Model, model_gen::mechanics::MechanicsError> {
    let progress = Progress::start(&path.display().to_string(), "deriving the mechanics");
    let model = Model::derive(linkage);
    progress.finish();
    model
}

/// `check`: every spec's diagnostics (rendered, then one line each), then a summary.
fn check(specs: &[PathBuf]) -> ExitCode {
    let (mut clean, mut problems) = (0usize, 0usize);
    for path in specs {
        match model_spec::load(path) {
            Ok(linkage) => match derive_showing_progress(path, &linkage) {
                // The names the generated module would have are part of what is checked.
                Ok(model) if let Err(e) = model_gen::emit::rust::generate(&model) => {
                    problems += 1;
                    eprintln!("{}\n", model_gen::emit::rust::explain(&e, &model));
                }
                Ok(model) => {
                    clean += 1;
                    for w in model_gen::warnings::of(&model) {
                        eprintln!("{w}");
                    }
                    eprintln!(
                        "ok: {} (`{}`: {} coordinates, {} actuated, {} closure{})",
                        path.display(),
                        linkage.name,
                        model.n(),
                        model.na(),
                        linkage.closures.len(),
                        if linkage.closures.len() == 1 { "" } else { "s" }
                    );
                }
                Err(e) => {
                    problems += 1;
                    eprintln!("{}: error: {e}", path.display());
                }
            },
            Err(e) => match e.diagnostics() {
                Some(d) => {
                    problems += d.len();
                    eprintln!("{}\n", render(d));
                    eprintln!("{}", d.one_line());
                    eprintln!("{}\n", d.summary());
                }
                None => {
                    problems += 1;
                    eprintln!("{}: error: {e}", path.display());
                }
            },
        }
    }
    let failed = specs.len() - clean;
    eprintln!(
        "checked {} spec{}: {clean} ok, {failed} with problems ({problems} error{})",
        specs.len(),
        if specs.len() == 1 { "" } else { "s" },
        if problems == 1 { "" } else { "s" },
    );
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}

fn load_model(spec: &Path) -> Result<Model, Failure> {
    let linkage = model_spec::load(spec).map_err(|e| match e.diagnostics() {
        Some(d) => Failure::input(format!(
            "{}\n\n{}\n{}",
            render(d),
            d.one_line(),
            d.summary()
        )),
        None => Failure::input(format!("error: {e}")),
    })?;
    let progress = Progress::start(&spec.display().to_string(), "deriving the mechanics");
    let model = Model::derive(&linkage);
    progress.finish();
    model.map_err(|e| Failure::input(format!("error: {e}")))
}

/// The Rust emitter (`model_gen::emit::rust`); a name clash is located in the spec.
fn emit_rust(model: &Model) -> Result<String, Failure> {
    model_gen::emit::rust::generate(model)
        .map_err(|e| Failure::input(model_gen::emit::rust::explain(&e, model)))
}

/// Writes `contents` to `path` unless the file already holds exactly that (so build systems
/// watching it see no change); stdout when no path is given.
fn write_output(path: Option<&Path>, contents: &str) -> Result<(), Failure> {
    let Some(path) = path else {
        return print_stdout(contents);
    };
    if std::fs::read(path).is_ok_and(|old| old == contents.as_bytes()) {
        eprintln!("{} is up to date", path.display());
        return Ok(());
    }
    std::fs::write(path, contents)
        .map_err(|e| Failure::input(format!("error: cannot write `{}`: {e}", path.display())))?;
    eprintln!("wrote {}", path.display());
    Ok(())
}

/// Writes to stdout; a closed pipe (`model-gen eval ... | head`) is not an error.
fn print_stdout(text: &str) -> Result<(), Failure> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(Failure::input(format!(
            "error: cannot write to stdout: {e}"
        ))),
        _ => Ok(()),
    }
}

/// `report`: the audit report of a spec.
fn report(spec: &Path, out: &Path) -> Result<(), Failure> {
    // ReportError renders spec diagnostics and I/O problems with their own `error:` prefix.
    let written =
        model_gen::report::write_report(spec, out).map_err(|e| Failure::input(e.to_string()))?;
    if written.is_empty() {
        println!("{}: the report is up to date", out.display());
    }
    for path in written {
        println!("wrote {}", path.display());
    }
    Ok(())
}

/// `--precision`.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
enum PrecisionArg {
    F64,
    F32,
}

fn generate(
    spec: &Path,
    output: Option<&Path>,
    precision: Option<PrecisionArg>,
) -> Result<(), Failure> {
    let mut model = load_model(spec)?;
    match precision {
        Some(PrecisionArg::F64) => model.linkage.precision = model_spec::Precision::F64,
        Some(PrecisionArg::F32) => model.linkage.precision = model_spec::Precision::F32,
        None => {}
    }
    for w in model_gen::warnings::of(&model) {
        eprintln!("{w}");
    }
    let progress = Progress::start(&spec.display().to_string(), "emitting Rust");
    let code = emit_rust(&model);
    progress.finish();
    write_output(output, &code?)
}

/// Progress on stderr for a step that takes long (a long chain derives for seconds): nothing for
/// the first two seconds, then a line every two seconds saying what is being done and for how
/// long, and one when it is done, so that a slow step is never mistaken for a hung one.
struct Progress {
    done: std::sync::mpsc::Sender<()>,
    ticker: Option<std::thread::JoinHandle<()>>,
}

impl Progress {
    const EVERY: std::time::Duration = std::time::Duration::from_secs(2);

    /// The quiet period: 2 s, or `MODEL_GEN_PROGRESS_AFTER` seconds (the tests set 0).
    fn quiet() -> std::time::Duration {
        std::env::var("MODEL_GEN_PROGRESS_AFTER")
            .ok()
            .and_then(|v| v.parse::<f64>().ok())
            .filter(|s| s.is_finite() && *s >= 0.0 && *s < 3600.0)
            .map_or(Self::EVERY, std::time::Duration::from_secs_f64)
    }

    fn start(what: &str, stage: &str) -> Self {
        let (done, wait) = std::sync::mpsc::channel::<()>();
        let label = format!("{what}: {stage}");
        let quiet = Self::quiet();
        let ticker = std::thread::spawn(move || {
            let started = std::time::Instant::now();
            let mut spoke = false;
            loop {
                let next = if spoke { Self::EVERY } else { quiet };
                match wait.recv_timeout(next) {
                    Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {
                        spoke = true;
                        eprintln!("{label}… ({:.0} s)", started.elapsed().as_secs_f64());
                    }
                    _ => {
                        if spoke {
                            eprintln!("{label}: done in {:.1} s", started.elapsed().as_secs_f64());
                        }
                        return;
                    }
                }
            }
        });
        Progress {
            done,
            ticker: Some(ticker),
        }
    }

    fn finish(mut self) {
        let _ = self.done.send(());
        if let Some(t) = self.ticker.take() {
            let _ = t.join();
        }
    }
}

fn overrides(params: &[(String, f64)]) -> Result<BTreeMap<String, f64>, Failure> {
    let mut map = BTreeMap::new();
    for (name, value) in params {
        if map.insert(name.clone(), *value).is_some() {
            return Err(Failure::input(format!(
                "error: --param `{name}` is given more than once"
            )));
        }
    }
    Ok(map)
}

fn eval(args: &EvalArgs) -> Result<(), Failure> {
    let model = load_model(&args.spec)?;
    let spec = args.spec.display();
    let fail = |e: model_gen::eval::EvalError| Failure::input(format!("error: {spec}: {e}"));
    let ev = Evaluator::new(&model, &overrides(&args.params)?).map_err(fail)?;
    let qa = match &args.q {
        Some(Numbers(q)) => q.clone(),
        None => {
            let q = ev.reference_state().map_err(fail)?;
            eprintln!("note: no --q given: evaluating at {}", ev.describe(&q));
            q
        }
    };
    let qd = match &args.qd {
        Some(Numbers(v)) => v.clone(),
        None => vec![0.0; model.na()],
    };
    let acceleration = match (&args.qdd, &args.tau) {
        (Some(Numbers(a)), _) => Acceleration::Given(a),
        (None, Some(Numbers(t))) => Acceleration::Forces(t),
        (None, None) => Acceleration::None,
    };
    let result = ev.evaluate_with(&qa, &qd, acceleration).map_err(fail)?;
    if args.json {
        let result = ev.with_regressor(result).map_err(fail)?;
        for note in &result.notes {
            eprintln!("note: {note}");
        }
        let text = serde_json::to_string_pretty(&result.to_json())
            .map_err(|e| Failure::input(format!("error: cannot write JSON: {e}")))?;
        print_stdout(&format!("{text}\n"))
    } else {
        print_stdout(&result.table())
    }
}

fn export_mjcf(
    spec: &Path,
    output: Option<&Path>,
    params: &[(String, f64)],
) -> Result<(), Failure> {
    let model = load_model(spec)?;
    let xml = model_gen::export::mjcf::to_mjcf(&model, &overrides(params)?)
        .map_err(|e| Failure::input(format!("error: {}: {e}", spec.display())))?;
    write_output(output, &xml)
}

/// The largest URDF read, in bytes: descriptions with inline meshes aside, robots are far
/// smaller, and a larger file is not one.
const MAX_URDF_BYTES: u64 = 16 << 20;

/// `import`: URDF → linkage → spec text, which must parse and validate (and derive) before it
/// is written.
fn import(urdf: &Path, output: Option<&Path>, name: Option<&str>) -> Result<(), Failure> {
    use std::io::Read;
    let shown = urdf.display().to_string();
    let read = || -> std::io::Result<String> {
        let file = std::fs::File::open(urdf)?;
        let meta = file.metadata()?;
        if !meta.is_file() || meta.len() > MAX_URDF_BYTES {
            return Err(std::io::Error::new(
                std::io::ErrorKind::InvalidInput,
                format!("not a regular file of at most {MAX_URDF_BYTES} bytes"),
            ));
        }
        let mut text = String::new();
        file.take(MAX_URDF_BYTES + 1).read_to_string(&mut text)?;
        Ok(text)
    };
    let text = read().map_err(|e| Failure::input(format!("error: cannot read `{shown}`: {e}")))?;
    let stem = |p: &Path| p.file_stem().map(|s| s.to_string_lossy().into_owned());
    let name = name
        .map(str::to_string)
        .or_else(|| output.and_then(stem))
        .or_else(|| stem(urdf))
        .unwrap_or_else(|| "robot".into());
    let linkage = model_gen::import::urdf::import(&text, &shown, &name)
        .map_err(|e| Failure::input(e.to_string()))?;
    let spec = model_spec::to_toml(&linkage);
    let target = output.map_or("<stdout>".to_string(), |p| p.display().to_string());
    let checked = model_spec::parse_str(&spec, &target).map_err(|d| {
        Failure::input(format!(
            "{}\n\nerror: the spec imported from `{shown}` breaks the rules above (the URDF's own values); nothing was written",
            render(&d)
        ))
    })?;
    Model::derive(&checked).map_err(|e| Failure::input(format!("error: {e}")))?;
    write_output(output, &spec)
}

/// `bench`: generate, build with a timing harness, time every public function.
fn bench(args: &BenchArgs) -> Result<(), Failure> {
    if args.states == 0 || args.rounds == 0 {
        return Err(Failure {
            message: "error: --states and --rounds must be at least 1".into(),
            code: 2,
        });
    }
    let spec = args.spec.display();
    let fail = |e: model_gen::bench::BenchError| Failure::input(format!("error: {spec}: {e}"));
    let mut model = load_model(&args.spec)?;
    let split = model_gen::bench::split_overrides(&model.linkage, &overrides(&args.params)?)
        .map_err(fail)?;
    if let Some(linkage) = &split.linkage {
        model = Model::derive(linkage).map_err(|e| Failure::input(format!("error: {e}")))?;
    }
    let code = emit_rust(&model)?;
    let options = model_gen::bench::Options {
        states: args.states,
        rounds: args.rounds,
        ..Default::default()
    };
    let report = model_gen::bench::run(&model, &code, &split.runtime, &options, |m| {
        eprintln!("model-gen: {m}")
    })
    .map_err(fail)?;
    for note in report.notes() {
        eprintln!("note: {note}");
    }
    if args.json {
        let text = serde_json::to_string_pretty(&report.to_json())
            .map_err(|e| Failure::input(format!("error: cannot write JSON: {e}")))?;
        print_stdout(&format!("{text}\n"))
    } else {
        print_stdout(&report.table())
    }
}
