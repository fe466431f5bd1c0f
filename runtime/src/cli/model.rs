//! `knee-rehab model`: the generated model at one state, with the keys of `model-gen eval
//! --json` (params, coordinates, q, qd, M, h, G, tau with --qdd, closure_residual) plus the foot,
//! its Jacobian, the foot force (the heel closure's constraint force; null for the device alone)
//! and the singularity measures. The patient is set up as `configure` does.

use clap::Args as ClapArgs;
use serde_json::{Map, Value, json};

use runtime::model::generated::{GeneratedDevice, GeneratedLeg};
use runtime::model::{LegPlacement, Mechanism, device_margin};
use runtime::setup::{SetupTargets, place_patient};

use super::{CliError, PatientArgs, parse_pair};

#[derive(Debug, ClapArgs)]
pub struct ModelArgs {
    /// Actuated angles Q1,Q2, rad.
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub q: [f64; 2],
    /// Actuated rates Q̇1,Q̇2, rad/s.
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub qd: Option<[f64; 2]>,
    /// Actuated accelerations Q̈1,Q̈2, rad/s² (adds tau).
    #[arg(long, value_parser = parse_pair, allow_hyphen_values = true)]
    pub qdd: Option<[f64; 2]>,
    #[command(flatten)]
    pub patient: PatientArgs,
    /// The device alone (knee_5bar) instead of device + leg (knee_5bar_leg).
    #[arg(long)]
    pub device_only: bool,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
}

fn evaluate<const N: usize, const NC: usize, const K: usize, const NL: usize>(
    model: &impl Mechanism<N, NC, K, NL>,
    a: &ModelArgs,
    guess: [f64; N],
) -> Result<Map<String, Value>, CliError> {
    let qd_a = a.qd.unwrap_or([0.0; 2]);
    let q = model.passive_coordinates(&a.q, &guess)?;
    let qd = model.full_velocity(&q, &qd_a)?;
    let r = model.reduced_dynamics(&q, &qd_a)?;
    let mut out = Map::new();
    let params: Map<String, Value> = model
        .parameters()
        .into_iter()
        .map(|(k, v)| (k, json!(v)))
        .collect();
    out.insert("model".into(), json!(model.name()));
    out.insert("params".into(), Value::Object(params));
    out.insert("coordinates".into(), json!(model.coordinates().as_slice()));
    out.insert("q".into(), json!(q.as_slice()));
    out.insert("qd".into(), json!(qd.as_slice()));
    out.insert("M".into(), json!(r.mass));
    out.insert("h".into(), json!(r.bias));
    out.insert("G".into(), json!(r.gravity));
    if let Some(qdd) = a.qdd {
        out.insert(
            "tau".into(),
            json!(model.inverse_dynamics(&q, &qd_a, &qdd)?),
        );
    }
    out.insert(
        "closure_residual".into(),
        json!(model.closure_residual(&q).as_slice()),
    );
    out.insert("foot".into(), json!(model.foot_position(&q)));
    out.insert("J_foot".into(), json!(model.foot_jacobian(&q)?));
    let serial = model.serial_measures(&q);
    let parallel = model.parallel_measures(&q);
    out.insert("serial_measures".into(), json!(serial.as_slice()));
    out.insert("parallel_measures".into(), json!(parallel.as_slice()));
    out.insert(
        "device_margin".into(),
        json!(device_margin(&serial, parallel[0])),
    );
    Ok(out)
}

pub fn run(a: &ModelArgs) -> Result<(), CliError> {
    let qdd = a.qdd.unwrap_or([0.0; 2]);
    let qd_a = a.qd.unwrap_or([0.0; 2]);
    let value = if a.device_only {
        let device = GeneratedDevice::new();
        let guess = [a.q[0], a.q[1], -1.44, 1.53];
        let mut out = evaluate(&device, a, guess)?;
        out.insert("foot_force".into(), Value::Null);
        Value::Object(out)
    } else {
        let patient = a.patient.build()?;
        let (setup, leg) = place_patient(&patient, &SetupTargets::default())?;
        let model = GeneratedLeg::new(leg)?;
        let guess = [a.q[0], a.q[1], -1.44, 1.53, 2.2, 1.15];
        let mut out = evaluate(&model, a, guess)?;
        let q = model.passive_coordinates(&a.q, &guess)?;
        let lambda = model.constraint_forces(&q, &qd_a, &qdd)?;
        out.insert("foot_force".into(), json!([lambda[2], lambda[3]]));
        out.insert("constraint_forces".into(), json!(lambda));
        out.insert("x".into(), json!(setup.x_m));
        out.insert("hip".into(), json!(leg.hip()));
        Value::Object(out)
    };
    if a.json {
        println!("{}", serde_json::to_string_pretty(&value)?);
    } else {
        print_table(&value);
    }
    Ok(())
}

fn print_table(v: &Value) {
    let get = |k: &str| v.get(k).cloned().unwrap_or(Value::Null);
    println!("{}", get("model"));
    if let (Some(names), Some(q), Some(qd)) = (
        get("coordinates").as_array().cloned(),
        get("q").as_array().cloned(),
        get("qd").as_array().cloned(),
    ) {
        println!("  {:<6} {:>12} {:>12}", "", "q", "qd");
        for ((n, q), qd) in names.iter().zip(&q).zip(&qd) {
            println!(
                "  {:<6} {:>12.6} {:>12.6}",
                n.as_str().unwrap_or("?"),
                q.as_f64().unwrap_or(f64::NAN),
                qd.as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    for key in [
        "M",
        "h",
        "G",
        "tau",
        "closure_residual",
        "foot",
        "J_foot",
        "foot_force",
        "serial_measures",
        "parallel_measures",
        "device_margin",
    ] {
        if let Some(value) = v.get(key) {
            println!("  {key:<18} {value}");
        }
    }
}
