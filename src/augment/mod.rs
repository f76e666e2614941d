//! The paper's augmentation effects, bit-exact to their definitions in docs/effects.md, and recipes of them.
//!
//! Each effect is a pure function over an [`RgbImage`] (`op` returns a new image, `op_mut` works in place)
//! and is described by an [`Effect`] value that serializes to JSON; a [`Recipe`] is an ordered list of
//! effects with a text form (`brightness(-50); rotate(115)`) and a JSON form that convert both ways.

pub mod geometric;
pub mod kernel;
pub mod light;
pub mod photometric;
pub mod preview;
pub mod recipe;

pub use light::{Light, Shape};
pub use recipe::{Recipe, RecipeError};

use image::RgbImage;
use serde::{Deserialize, Serialize};

/// An integer parameter written as a JSON float and read from either form.
mod integral {
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub fn serialize<S: Serializer>(v: &i32, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_f64(f64::from(*v))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<i32, D::Error> {
        let v = f64::deserialize(d)?;
        if v.fract() != 0.0 || v < f64::from(i32::MIN) || v > f64::from(i32::MAX) {
            return Err(D::Error::custom(format!("{v} is not an integer")));
        }
        Ok(v as i32)
    }
}

/// One effect with its parameters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "effect", rename_all = "lowercase", deny_unknown_fields)]
pub enum Effect {
    /// `out = clamp(I + c)`.
    Brightness {
        /// The constant added (negative darkens). Written as a JSON float (`-50.0`), like the `c` of
        /// contrast and saturation, so that readers which type a JSON field once for every sample
        /// (Apache Arrow, under Hugging Face `datasets`) see one type; read as an integer or an integral
        /// float.
        #[serde(
            serialize_with = "integral::serialize",
            deserialize_with = "integral::deserialize"
        )]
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

    /// Applies the effect to a copy (made by the effect itself where it can write straight from
    /// the source: one pass over the image instead of two).
    #[must_use = "the function does not modify the original image"]
    pub fn apply(&self, image: &RgbImage) -> RgbImage {
        match *self {
            Effect::Brightness { c } => photometric::brightness(image, c),
            Effect::Saturation { c } => photometric::saturation(image, c),
            Effect::Sharpen => kernel::sharpen(image),
            Effect::Rotate { deg } => geometric::rotate(image, deg),
            _ => {
                let mut out = image.clone();
                self.apply_mut(&mut out);
                out
            }
        }
    }
}

#[cfg(test)]
mod proptests {
    use super::*;
    use proptest::prelude::*;

    fn arbitrary_image() -> impl Strategy<Value = RgbImage> {
        (2u32..24, 1u32..12).prop_flat_map(|(w, h)| {
            proptest::collection::vec(any::<u8>(), (w * h * 3) as usize)
                .prop_map(move |data| RgbImage::from_raw(w, h, data).expect("sized"))
        })
    }

    fn global_effect() -> impl Strategy<Value = Effect> {
        prop_oneof![
            (-255i32..=255).prop_map(|c| Effect::Brightness { c }),
            (0.05f64..4.0).prop_map(|c| Effect::Contrast { c }),
            Just(Effect::Equalize),
            Just(Effect::Sharpen),
            Just(Effect::Blur),
            (0.0f64..3.0).prop_map(|c| Effect::Saturation { c }),
            (-720.0f64..720.0).prop_map(|deg| Effect::Rotate { deg }),
        ]
    }

    fn light_effect() -> impl Strategy<Value = Light> {
        (
            0usize..3,
            -30i32..60,
            -10i32..20,
            1u32..45,
            5u32..=255,
            any::<bool>(),
            any::<bool>(),
        )
            .prop_map(|(s, cx, cy, size, peak, up, flipped)| Light {
                shape: [Shape::Circle, Shape::Square, Shape::Trapezoid][s],
                cx,
                cy,
                size,
                peak,
                sign: if up { 1 } else { -1 },
                flipped,
            })
    }

    proptest! {
        #[test]
        fn identities(img in arbitrary_image()) {
            for e in [Effect::Brightness { c: 0 }, Effect::Contrast { c: 1.0 }, Effect::Saturation { c: 1.0 }, Effect::Rotate { deg: 0.0 }, Effect::Rotate { deg: 360.0 }] {
                prop_assert_eq!(&e.apply(&img), &img, "{}", e);
            }
        }

        #[test]
        fn global_effects_commute_with_rotation(img in arbitrary_image(), e in global_effect(), deg in -400.0f64..400.0) {
            let r = Effect::Rotate { deg };
            prop_assert_eq!(e.apply(&r.apply(&img)), r.apply(&e.apply(&img)), "{}", e);
        }

        #[test]
        fn the_copying_and_in_place_forms_agree(img in arbitrary_image(), e in prop_oneof![global_effect(), light_effect().prop_map(Effect::Light)]) {
            let mut in_place = img.clone();
            e.apply_mut(&mut in_place);
            prop_assert_eq!(e.apply(&img), in_place, "{}", e);
        }

        #[test]
        fn outputs_keep_the_size(img in arbitrary_image(), e in global_effect()) {
            let out = e.apply(&img);
            prop_assert_eq!(out.dimensions(), img.dimensions());
        }

        #[test]
        fn light_touches_only_its_bounding_box(img in arbitrary_image(), l in light_effect()) {
            let out = light::light(&img, &l);
            let w = i64::from(img.width());
            let reach = i64::from(l.size.div_ceil(2));
            for (x, y, p) in out.enumerate_pixels() {
                let dx = light::circular_dx(i64::from(x), i64::from(l.cx), w);
                let dy = i64::from(y) - i64::from(l.cy);
                if dx.abs() > reach || dy.abs() > reach {
                    prop_assert_eq!(p, img.get_pixel(x, y), "({}, {}) is outside the box", x, y);
                }
                // And inside, a light never darkens, a shadow never brightens.
                let before = img.get_pixel(x, y).0;
                for (after, was) in p.0.iter().zip(before) {
                    let monotone = if l.sign > 0 { *after >= was } else { *after <= was };
                    prop_assert!(monotone, "({}, {}) moved the wrong way", x, y);
                }
            }
        }

        #[test]
        fn equalizing_twice_changes_nothing_more(img in arbitrary_image()) {
            // Holds whenever no grey level but the first maps to 0, which is always the case below 510 pixels.
            let once = photometric::equalize(&img);
            prop_assert_eq!(photometric::equalize(&once), once);
        }

        #[test]
        fn a_deferred_final_rotation_turns_to_the_whole_recipe(img in arbitrary_image(), effects in proptest::collection::vec(prop_oneof![global_effect(), light_effect().prop_map(Effect::Light)], 0..4), deg in proptest::option::of(-400.0f64..400.0)) {
            let mut effects = effects;
            effects.extend(deg.map(|deg| Effect::Rotate { deg }));
            let r = Recipe(effects);
            let (partial, roll) = r.apply_deferring_roll(&img);
            prop_assert!(roll < img.width());
            prop_assert_eq!(geometric::roll(&partial, roll), r.apply(&img), "{}", r);
        }

        #[test]
        fn recipe_text_round_trips(effects in proptest::collection::vec(prop_oneof![global_effect(), light_effect().prop_map(Effect::Light)], 0..5)) {
            let r = Recipe(effects);
            let back = Recipe::parse(&r.to_string()).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert_eq!(&back, &r);
            prop_assert_eq!(Recipe::from_json(&r.to_json()).map_err(|e| TestCaseError::fail(e.to_string()))?, r);
        }
    }
}
