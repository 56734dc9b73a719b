//! The `[otr]` presets `otr.variant` names (`variants.toml`), and the label a run gets from them
//! (`rl plot`'s curves, `rl report`'s tables).

use crate::config::{merge, TrainConfig};
use anyhow::{bail, Result};

/// The presets: each table's keys are laid under the keys a file or `--set` gives beside the
/// variant.
pub const VARIANTS: &str = include_str!("variants.toml");

/// The `[otr]` keys of the preset `name`.
pub fn variant(name: &str) -> Result<toml::Value> {
    let Some(toml::Value::Table(mut own)) = variants().remove(name) else {
        bail!("otr.variant '{name}' is not one of: {}", variant_names().join(", "));
    };
    match own.remove("base") {
        Some(toml::Value::String(base)) => {
            let mut v = variant(&base)?;
            merge(&mut v, toml::Value::Table(own));
            Ok(v)
        }
        _ => Ok(toml::Value::Table(own)),
    }
}

/// The names of the embedded presets.
pub fn variant_names() -> Vec<String> {
    variants().keys().cloned().collect()
}

/// The embedded presets, each as written (before its `base` is resolved).
fn variants() -> toml::Table {
    toml::from_str(VARIANTS).expect("the embedded otr variants parse")
}

/// "otr [VARIANT]", with the `[otr]` keys in which the run departs from its variant's preset
/// (`otr [tr, entropy="none"]`). A run that names a variant is labelled by the preset it departs
/// from least (its own on a tie), so that `--set otr.max_kl=0 --set otr.max_kl_spread=0` on `tr`
/// and `--set otr.variant=ent`, one configuration, are one curve. A run from before the variants
/// were named ran the paper's reading: "otr", or "otr [KEY=VALUE, ...]" with the keys it set
/// otherwise than the `paper` preset (of those it has). `otr` is the run's `[otr]` table.
pub fn label(otr: &toml::Value) -> String {
    let variant = otr.get("variant").and_then(|v| v.as_str());
    let mut name = variant.unwrap_or("paper").to_string();
    let mut departures = departures_from(otr, &name);
    if variant.is_some() {
        for other in variant_names() {
            let d = departures_from(otr, &other);
            if d.len() < departures.len() {
                (name, departures) = (other, d);
            }
        }
    }
    let parts: Vec<String> = variant.map(|_| name).into_iter().chain(departures).collect();
    if parts.is_empty() {
        "otr".into()
    } else {
        format!("otr [{}]", parts.join(", "))
    }
}

/// The `[otr]` keys of `otr` that differ from the variant `name` as a run gets it (its preset laid
/// over the embedded defaults; the `variant` key aside), as KEY=VALUE. A key the preset leaves to
/// the defaults is compared too, so `--set otr.lr_schedule=linear` on `ent` is not `ent`; a key
/// the run's config lacks (written before the key existed) counts as the value the code had
/// before it, the paper's reading (`OtrConfig::default()`): a run from before `lr_schedule` ran
/// at a constant rate, so it is `ent`, not `anneal`.
fn departures_from(otr: &toml::Value, name: &str) -> Vec<String> {
    let Some(resolved) = resolved(name) else { return Vec::new() };
    let before = toml::Value::try_from(super::OtrConfig::default()).ok();
    resolved
        .iter()
        .filter(|(k, _)| k.as_str() != "variant")
        .filter_map(|(k, want)| match otr.get(k).or_else(|| before.as_ref().and_then(|b| b.get(k))) {
            Some(got) if !crate::util::same_value(got, want) => Some(format!("{k}={}", crate::util::show_value(got))),
            _ => None,
        })
        .collect()
}

/// The `[otr]` table of the embedded configuration with `otr.variant = name`.
pub(crate) fn resolved(name: &str) -> Option<toml::Table> {
    let c = TrainConfig::default_config().with_settings(&[format!("otr.variant={name}")]).ok()?;
    match toml::from_str::<toml::Table>(&c.to_toml()).ok()?.remove("otr")? {
        toml::Value::Table(t) => Some(t),
        _ => None,
    }
}
