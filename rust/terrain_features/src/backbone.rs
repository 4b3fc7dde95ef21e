//! Backbones behind one trait: a frozen ImageNet ConvNet run fully convolutionally over the
//! whole frame, giving a grid of feature vectors (no per-patch loop).
//!
//! This module is the registry: backbones by name ([`by_name`]) and where their shipped weights
//! are. Each backbone lives in a file of its own ([`crate::efficientnet_features`],
//! [`crate::paper_features`], [`crate::downscaled`]) and honours [`crate::contract::Backbone`].

use std::path::Path;

pub use crate::contract::{Backbone, BackboneError, FeatureGrid};
pub use crate::downscaled::{shrink, Downscaled};
pub use crate::efficientnet_features::{hypercolumn, EfficientNetFeatures, BASE_TAP, TAPS};

/// One backbone the registry knows: its name, how its weights are loaded, and the weights file
/// it ships with. A new backbone is its own file and one line of [`REGISTRY`]'s table.
pub struct BackboneEntry {
    pub name: &'static str,
    pub load: fn(&Path) -> Result<Box<dyn Backbone>, BackboneError>,
    /// The shipped weights' file name in [`models_dir`].
    pub weights_file: &'static str,
}

/// Every backbone by name: [`by_name`], [`default_weights_for`] and the error for an unknown
/// name all read this table, whose lines are the `backbones!` table in `lib.rs`.
pub const REGISTRY: &[BackboneEntry] = crate::BACKBONES;

/// Declares the backbones, once, in `lib.rs`: each line `module::Type, "name", weights_file;`
/// is a backbone's module (its file, `Type` implementing [`Backbone`] with a
/// `load(&Path) -> Result<Type, _>`) and its [`BackboneEntry`], so a new backbone is its file and
/// one line there.
macro_rules! backbones {
    ($($module:ident :: $backbone:ident, $name:literal, $weights_file:expr;)*) => {
        $(pub mod $module;)*

        /// The lines of [`backbone::REGISTRY`], in order.
        const BACKBONES: &[$crate::backbone::BackboneEntry] = &[$($crate::backbone::BackboneEntry {
            name: $name,
            load: |w| Ok(Box::new($module::$backbone::load(w)?)),
            weights_file: $weights_file,
        }),*];
    };
}

/// The registry's entry for a plain name (no `/<n>`).
fn entry(name: &str) -> Option<&'static BackboneEntry> {
    REGISTRY.iter().find(|e| e.name == name)
}

/// The registry's names, `, `-separated, for help texts and errors.
pub fn names() -> String {
    REGISTRY.iter().map(|e| e.name).collect::<Vec<_>>().join(", ")
}

/// The error for a name the registry does not know, listing what it does.
fn unknown(name: &str) -> BackboneError {
    BackboneError::Unknown { name: name.into(), known: names(), max_downscale: MAX_DOWNSCALE }
}

/// A backbone by name with its weights file. "paper" needs a file of trained `paper` weights
/// (see [`crate::paper_features`]); without one it is an error, never random weights passed off as
/// pretrained. `<name>/<n>` (n from 2 to 8) is `<name>` on the frame shrunk n times
/// ([`Downscaled`]), with `<name>`'s weights.
pub fn by_name(name: &str, weights: &Path) -> Result<Box<dyn Backbone>, BackboneError> {
    if let Some((inner, factor)) = name.rsplit_once('/') {
        let factor =
            factor.parse::<usize>().ok().filter(|f| (2..=MAX_DOWNSCALE).contains(f)).ok_or_else(|| unknown(name))?;
        return Ok(Box::new(Downscaled::new(by_name(inner, weights)?, factor)));
    }
    (entry(name).ok_or_else(|| unknown(name))?.load)(weights)
}

/// The largest `<name>/<n>` shrink factor: beyond it a 640×480 frame is smaller than the
/// networks' receptive fields.
pub const MAX_DOWNSCALE: usize = 8;

/// The shipped default weights' file name (stem + blocks 0-7) in [`models_dir`].
pub const DEFAULT_WEIGHTS_FILE: &str = "efficientnet-lite0-blocks8.safetensors";

/// The environment variable naming the folder of the shipped weights, for installs that keep
/// them elsewhere.
pub const MODELS_ENV: &str = "TERRAIN_NAV_MODELS";

/// Where the shipped weights are, looked up at run time (not fixed when compiled, so an
/// installed node does not read the build machine's checkout): [`MODELS_ENV`] if set; else
/// `<prefix>/share/terrain_nav/models` for a node installed by catkin as
/// `<prefix>/lib/terrain_nav/<node>`, if the weights are there; else the checkout's `models/`.
pub fn models_dir() -> std::path::PathBuf {
    models_dir_from(std::env::var_os(MODELS_ENV), std::env::current_exe().ok())
}

fn models_dir_from(env: Option<std::ffi::OsString>, exe: Option<std::path::PathBuf>) -> std::path::PathBuf {
    if let Some(dir) = env.filter(|d| !d.is_empty()) {
        return dir.into();
    }
    let installed = exe
        .as_deref()
        .and_then(|e| e.parent()?.parent()?.parent().map(|prefix| prefix.join("share/terrain_nav/models")))
        .filter(|d| d.join(DEFAULT_WEIGHTS_FILE).is_file());
    installed.unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models"))
}

/// The shipped default weights (stem + blocks 0-7).
pub fn default_weights() -> std::path::PathBuf {
    models_dir().join(DEFAULT_WEIGHTS_FILE)
}

/// The shipped weights of the backbone `name` (a `<name>/<n>` uses `<name>`'s), from
/// [`REGISTRY`]; a name it does not know gets the default backbone's (loading them then says
/// the name is unknown).
pub fn default_weights_for(name: &str) -> std::path::PathBuf {
    let file = entry(name.split('/').next().unwrap_or(name)).map_or(DEFAULT_WEIGHTS_FILE, |e| e.weights_file);
    models_dir().join(file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_models_folder_is_found_at_run_time() {
        let checkout = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
        assert_eq!(models_dir_from(Some("/opt/w".into()), None), Path::new("/opt/w"), "the variable wins");
        assert_eq!(models_dir_from(Some("".into()), None), checkout, "an empty variable is unset");
        // An installed node: <prefix>/lib/terrain_nav/<node> with <prefix>/share/terrain_nav/models.
        let prefix = std::env::temp_dir().join(format!("terrain_models_{}", std::process::id()));
        let share = prefix.join("share/terrain_nav/models");
        let exe = prefix.join("lib/terrain_nav/terrain_classifier");
        assert_eq!(models_dir_from(None, Some(exe.clone())), checkout, "nothing installed there yet");
        std::fs::create_dir_all(&share).unwrap();
        std::fs::write(share.join(DEFAULT_WEIGHTS_FILE), b"w").unwrap();
        assert_eq!(models_dir_from(None, Some(exe)), share);
        std::fs::remove_dir_all(&prefix).ok();
        assert!(default_weights().is_file(), "{}", default_weights().display());
    }

    #[test]
    fn names_select_backbones_and_their_weights() {
        assert!(by_name("efficientnet-lite0/9", Path::new("/none"))
            .err()
            .unwrap()
            .to_string()
            .contains("unknown backbone \"efficientnet-lite0/9\""));
        assert!(by_name("efficientnet-lite0/x", Path::new("/none")).is_err());
        assert_eq!(default_weights_for("paper/2"), default_weights_for("paper"));
        assert!(default_weights_for("paper").ends_with("paper-distilled.safetensors"));
        // The error lists what the registry holds.
        let unknown = by_name("resnet", Path::new("/none")).err().unwrap().to_string();
        assert!(unknown.contains("known: efficientnet-lite0, paper,"), "{unknown}");
        for e in REGISTRY {
            assert!(models_dir().join(e.weights_file).is_file(), "{} ships no {}", e.name, e.weights_file);
        }
    }
}
