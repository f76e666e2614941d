//! The paper's augmentation effects, bit-exact to `shared/spec/effects.md`, and recipes of them.
//!
//! Each effect is a pure function over an [`RgbImage`] (`op` returns a new image, `op_mut` works in place)
//! and is described by an [`Effect`] value that serializes to JSON; a [`Recipe`] is an ordered list of
//! effects with a text form (`brightness(-50); rotate(115)`) and a JSON form that convert both ways.

pub mod geometric;
pub mod kernel;
pub mod light;
pub mod photometric;
pub mod recipe;

pub use light::{Light, Shape};
pub use recipe::{Recipe, RecipeError};

use image::RgbImage;
use serde::{Deserialize, Serialize};

/// One effect with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "effect", rename_all = "lowercase", deny_unknown_fields)]
pub enum Effect {
    /// `out = clamp(I + c)`.
    Brightness {
        /// The constant added (negative darkens).
        c: i32,
    },
    /// `out = clamp(round(64 + c·(I − 64)))`.
    Contrast {
        /// The contrast factor (> 0).
        c: f64,
    },
    /// Per-channel histogram equalization.
    Equalize,
    /// The 3 × 3 sharpening kernel.
    Sharpen,
    /// The 5 × 5 box blur.
    Blur,
    /// HSV saturation scaled by `c`.
    Saturation {
        /// The factor (≥ 0).
        c: f64,
    },
    /// Circular rotation by `deg` degrees.
    Rotate {
        /// Degrees.
        deg: f64,
    },
    /// A local light or shadow.
    Light(Light),
}

impl Effect {
    /// The effect's name in recipes.
    pub fn name(&self) -> &'static str {
        match self {
            Effect::Brightness { .. } => "brightness",
            Effect::Contrast { .. } => "contrast",
            Effect::Equalize => "equalize",
            Effect::Sharpen => "sharpen",
            Effect::Blur => "blur",
            Effect::Saturation { .. } => "saturation",
            Effect::Rotate { .. } => "rotate",
            Effect::Light(_) => "light",
        }
    }

    /// Whether the effect is local (a light shape); every other effect commutes with rotation.
    pub fn is_local(&self) -> bool {
        matches!(self, Effect::Light(_))
    }

    /// Applies the effect in place.
    pub fn apply_mut(&self, image: &mut RgbImage) {
        match *self {
            Effect::Brightness { c } => photometric::brightness_mut(image, c),
            Effect::Contrast { c } => photometric::contrast_mut(image, c),
            Effect::Equalize => photometric::equalize_mut(image),
            Effect::Sharpen => kernel::sharpen_mut(image),
            Effect::Blur => kernel::blur_mut(image),
            Effect::Saturation { c } => photometric::saturation_mut(image, c),
            Effect::Rotate { deg } => geometric::rotate_mut(image, deg),
            Effect::Light(ref l) => light::light_mut(image, l),
        }
    }

    /// Applies the effect to a copy.
    #[must_use = "the function does not modify the original image"]
    pub fn apply(&self, image: &RgbImage) -> RgbImage {
        let mut out = image.clone();
        self.apply_mut(&mut out);
        out
    }
}
