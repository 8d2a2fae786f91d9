//! The sim's drives served over ADS (`--drives ads:...`): the PLC side that driveio
//! talks to, and what taut last wrote to `enable`, said at the end.

use anyhow::{Context, Result};
use std::path::Path;
use taut::drive::plc_type::PlcType;
use taut::drive::sim_plc::SimPlc;
use taut::drive::spec::DriveSpec;
use taut::drive::symbols::SymbolMap;

/// The drives served over ADS, when `--drives` names an ADS target.
pub fn serve(
    drives: &str,
    drives_map: Option<&Path>,
    mistype: Option<&str>,
    n: usize,
) -> Result<Option<SimPlc>> {
    let t = match drives.parse::<DriveSpec>().context("--drives")? {
        DriveSpec::Sim => return Ok(None),
        DriveSpec::Ads(t) => t,
    };
    let map = match drives_map {
        Some(p) => SymbolMap::load(p)?,
        None => SymbolMap::default(),
    };
    map.validate()?;
    let mistype = match mistype {
        Some(m) => {
            let (sym, ty) = m
                .split_once('=')
                .context("--ads-mistype: expected SYMBOL=TYPE")?;
            let ty = PlcType::parse(ty.trim())
                .with_context(|| format!("--ads-mistype: unknown PLC type `{ty}`"))?;
            let sym = sym.trim();
            anyhow::ensure!(
                map.roles().any(|r| map.name(r) == sym),
                "--ads-mistype: `{sym}` is not a symbol of {}",
                map.source
            );
            Some((sym, ty))
        }
        None => None,
    };
    let plc = SimPlc::serve_mistyped(&t, &map, n, mistype)?;
    eprintln!("sim: serving the drives over ADS at {t} ({})", map.source);
    Ok(Some(plc))
}

/// Says what taut last wrote to `enable`, and when it first fell to FALSE.
pub fn report_enable(p: &SimPlc) {
    let e = p.enable_seen();
    let word = |b: bool| if b { "TRUE" } else { "FALSE" };
    let fell = match (e.fell_at_tick, e.value, e.ever_true) {
        (Some(k), ..) => format!("at tick {k}"),
        (None, false, true) => "after the sim's last tick".to_string(),
        (None, ..) => "never".to_string(),
    };
    eprintln!(
        "sim: ADS enable at the end: {} ({} writes, TRUE at some point: {}, first fell to FALSE: {fell})",
        word(e.value),
        e.writes,
        if e.ever_true { "yes" } else { "no" }
    );
}
