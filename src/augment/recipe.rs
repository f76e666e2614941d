//! Recipes: effects applied left to right, as text (`brightness(-50); light(shape=circle, cx=100, cy=60,
//! size=40, peak=160, sign=-1); rotate(115)`) or as JSON (`schemas/recipe.schema.json`).

use super::{Effect, Light, Shape};
use image::RgbImage;
use serde::{Deserialize, Serialize};
use std::borrow::Cow;
use std::fmt;

/// An ordered list of effects.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Recipe(pub Vec<Effect>);

/// A recipe that does not parse or validate: what is wrong and where in the text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RecipeError {
    /// The recipe text.
    pub text: String,
    /// Byte range of the offending part.
    pub span: (usize, usize),
    /// What is wrong and what to do.
    pub message: String,
}

impl fmt::Display for RecipeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let col = self.text[..self.span.0].chars().count();
        let len = self.text[self.span.0..self.span.1].chars().count().max(1);
        write!(
            f,
            "invalid recipe at column {}: {}\n  {}\n  {}{}",
            col + 1,
            self.message,
            self.text,
            " ".repeat(col),
            "^".repeat(len)
        )
    }
}

impl std::error::Error for RecipeError {}

/// The effects a recipe may name.
pub const EFFECTS: [&str; 8] = [
    "brightness",
    "contrast",
    "equalize",
    "sharpen",
    "blur",
    "saturation",
    "rotate",
    "light",
];

struct Parser<'a> {
    text: &'a str,
}

impl Parser<'_> {
    fn err(&self, span: (usize, usize), message: impl Into<String>) -> RecipeError {
        RecipeError {
            text: self.text.to_string(),
            span,
            message: message.into(),
        }
    }
}

/// Trims `s` (which starts at byte `at` of the text) and returns it with its new start.
fn trimmed(s: &str, at: usize) -> (&str, usize) {
    let lead = s.len() - s.trim_start().len();
    (s.trim(), at + lead)
}

impl Recipe {
    /// Parses the text form. An empty text is the empty recipe.
    ///
    /// # Errors
    /// A [`RecipeError`] pointing at the unknown effect, the missing, unknown or out-of-range parameter.
    pub fn parse(text: &str) -> Result<Recipe, RecipeError> {
        let p = Parser { text };
        let mut effects = Vec::new();
        let mut at = 0;
        for part in text.split(';') {
            let (item, start) = trimmed(part, at);
            at += part.len() + 1;
            if item.is_empty() {
                if text.trim().is_empty() || start >= text.trim_end().len() {
                    continue;
                }
                return Err(p.err((start, start + 1), "empty effect between `;`"));
            }
            effects.push(parse_effect(&p, item, start)?);
        }
        Ok(Recipe(effects))
    }

    /// Parses the JSON form (an array of effect objects) and validates the parameters.
    ///
    /// # Errors
    /// Bad JSON, an unknown effect or field, a parameter out of range.
    pub fn from_json(json: &str) -> crate::Result<Recipe> {
        let r: Recipe = serde_json::from_str(json)
            .map_err(|e| crate::Error::invalid(format!("not a recipe: {e}")))?;
        for (i, e) in r.0.iter().enumerate() {
            validate(e).map_err(|m| {
                crate::Error::invalid(format!("effect {} ({}): {m}", i + 1, e.name()))
            })?;
        }
        Ok(r)
    }

    /// The JSON form.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).expect("a recipe serializes")
    }

    /// Applies the effects left to right to a copy of `image`.
    #[must_use = "the function does not modify the original image"]
    pub fn apply(&self, image: &RgbImage) -> RgbImage {
        apply_effects(&self.0, image).into_owned()
    }

    /// [`Recipe::apply`] but for a final rotation, which is returned as the turn (in columns) still to
    /// make: an encoder that reads columns in any order makes it without a turned copy
    /// ([`crate::shard::Codec::encode_rolled`]). With no other effect the source itself comes back.
    pub fn apply_deferring_roll<'a>(&self, image: &'a RgbImage) -> (Cow<'a, RgbImage>, u32) {
        match self.0.split_last() {
            Some((Effect::Rotate { deg }, rest)) => (
                apply_effects(rest, image),
                super::geometric::rotation_shift(*deg, image.width()),
            ),
            _ => (apply_effects(&self.0, image), 0),
        }
    }

    /// Applies the effects left to right in place.
    pub fn apply_mut(&self, image: &mut RgbImage) {
        for e in &self.0 {
            e.apply_mut(image);
        }
    }
}

/// `effects` left to right on `image`: the first one makes the copy (itself, where it can:
/// [`Effect::apply`]), the others work on it in place; no effects, the image itself.
fn apply_effects<'a>(effects: &[Effect], image: &'a RgbImage) -> Cow<'a, RgbImage> {
    let Some((first, rest)) = effects.split_first() else {
        return Cow::Borrowed(image);
    };
    let mut out = first.apply(image);
    for e in rest {
        e.apply_mut(&mut out);
    }
    Cow::Owned(out)
}

/// Checks an effect's parameters against their ranges (the reason, for the caller to place).
fn validate(e: &Effect) -> std::result::Result<(), crate::error::Reason> {
    match *e {
        Effect::Brightness { c } if !(-255..=255).contains(&c) => {
            Err(format!("c = {c} is outside −255..=255").into())
        }
        Effect::Contrast { c } if !(c.is_finite() && c > 0.0) => {
            Err(format!("c = {c} must be a positive number").into())
        }
        Effect::Saturation { c } if !(c.is_finite() && c >= 0.0) => {
            Err(format!("c = {c} must be a number ≥ 0").into())
        }
        Effect::Rotate { deg } if !deg.is_finite() => Err("deg must be a finite number".into()),
        Effect::Light(l) => {
            check_light(l.size.into(), l.peak.into(), l.sign.into()).map_err(|e| e.1)
        }
        _ => Ok(()),
    }
}

/// Checks a light's size, peak and sign (for the text and the JSON form alike); a failure names the
/// parameter, so the text parser can point at it.
fn check_light(
    size: i64,
    peak: i64,
    sign: i64,
) -> Result<(), (&'static str, crate::error::Reason)> {
    if size < 1 {
        return Err(("size", "size must be at least 1 pixel".into()));
    }
    if !(5..=255).contains(&peak) {
        return Err((
            "peak",
            format!("peak must be within 5..=255 (it fades to 5 at the edge), not {peak}").into(),
        ));
    }
    if sign != 1 && sign != -1 {
        return Err((
            "sign",
            format!("sign must be +1 (light) or -1 (shadow), not {sign}").into(),
        ));
    }
    Ok(())
}

/// A span of the text (start and end byte).
type Span = (usize, usize);

/// An effect's arguments: positional (`brightness(-50)`) and named (`light(shape=circle, …)`), each
/// with its span.
struct Args<'a> {
    positional: Vec<(&'a str, Span)>,
    named: Vec<(&'a str, &'a str, Span)>,
}

/// Splits the text between an effect's parentheses (which starts at byte `at`) at its commas.
fn split_args<'a>(p: &Parser, args: &'a str, mut at: usize) -> Result<Args<'a>, RecipeError> {
    let mut out = Args {
        positional: Vec::new(),
        named: Vec::new(),
    };
    if args.trim().is_empty() {
        return Ok(out);
    }
    for raw in args.split(',') {
        let (arg, a) = trimmed(raw, at);
        at += raw.len() + 1;
        let span = (a, a + arg.len());
        if arg.is_empty() {
            return Err(p.err((a, a + 1), "empty parameter"));
        }
        match arg.split_once('=') {
            Some((k, v)) => out.named.push((k.trim(), v.trim(), span)),
            None => out.positional.push((arg, span)),
        }
    }
    Ok(out)
}

/// A whole number, `+` allowed.
fn integer(p: &Parser, text: &str, span: Span, what: &str) -> Result<i64, RecipeError> {
    let t = text.strip_prefix('+').unwrap_or(text);
    t.parse::<i64>()
        .map_err(|_| p.err(span, format!("{what}: `{text}` is not a whole number")))
}

/// `light(shape=…, cx=…, cy=…, size=…, peak=…, sign=…[, flipped=…])`; `whole` is the effect's span.
fn parse_light(p: &Parser, args: &Args, whole: Span) -> Result<Effect, RecipeError> {
    if let Some((_, span)) = args.positional.first() {
        return Err(p.err(*span, "light takes named parameters: light(shape=circle, cx=X, cy=Y, size=S, peak=A, sign=+1)"));
    }
    const KEYS: [&str; 7] = ["shape", "cx", "cy", "size", "peak", "sign", "flipped"];
    if let Some((k, _, span)) = args.named.iter().find(|(k, _, _)| !KEYS.contains(k)) {
        return Err(p.err(
            *span,
            format!("unknown parameter `{k}` (light takes: {})", KEYS.join(", ")),
        ));
    }
    let get = |key: &str| {
        args.named
            .iter()
            .find(|(k, _, _)| *k == key)
            .map(|(_, v, s)| (*v, *s))
    };
    let need = |key: &str| get(key).ok_or_else(|| p.err(whole, format!("light needs `{key}=`")));
    let (shape, ss) = need("shape")?;
    let shape = match shape {
        "circle" => Shape::Circle,
        "square" => Shape::Square,
        "trapezoid" => Shape::Trapezoid,
        other => {
            return Err(p.err(
                ss,
                format!("shape `{other}` is not circle, square or trapezoid"),
            ));
        }
    };
    let int = |key: &str| -> Result<(i64, Span), RecipeError> {
        let (v, s) = need(key)?;
        Ok((integer(p, v, s, key)?, s))
    };
    let (cx, cxs) = int("cx")?;
    let (cy, cys) = int("cy")?;
    let (size, sizes) = int("size")?;
    let (peak, peaks) = int("peak")?;
    let (sign, signs) = int("sign")?;
    let flipped = match get("flipped") {
        None | Some(("false", _)) => false,
        Some(("true", _)) => true,
        Some((v, s)) => {
            return Err(p.err(s, format!("flipped: `{v}` is not true or false")));
        }
    };
    check_light(size, peak, sign).map_err(|(key, m)| {
        let span = match key {
            "size" => sizes,
            "peak" => peaks,
            _ => signs,
        };
        p.err(span, m)
    })?;
    let fits = |v: i64, s: Span, what: &str| {
        i32::try_from(v).map_err(|_| p.err(s, format!("{what} is out of range")))
    };
    Ok(Effect::Light(Light {
        shape,
        cx: fits(cx, cxs, "cx")?,
        cy: fits(cy, cys, "cy")?,
        size: u32::try_from(size)
            .map_err(|_| p.err(sizes, "size is out of range"))?
            .min(1 << 16),
        // In range: checked above.
        peak: peak as u32,
        sign: sign as i32,
        flipped,
    }))
}

fn parse_effect(p: &Parser, item: &str, start: usize) -> Result<Effect, RecipeError> {
    let (name, args, args_at) = match item.find('(') {
        Some(open) => {
            if !item.ends_with(')') {
                return Err(p.err((start + open, start + item.len()), "missing `)`"));
            }
            (
                item[..open].trim(),
                &item[open + 1..item.len() - 1],
                start + open + 1,
            )
        }
        None => (item, "", start + item.len()),
    };
    let name_span = (start, start + name.len());
    let args = split_args(p, args, args_at)?;
    let Args { positional, named } = &args;
    let whole = (start, start + item.len());
    let number = |text: &str, span: (usize, usize), what: &str| -> Result<f64, RecipeError> {
        let t = text.strip_prefix('+').unwrap_or(text);
        t.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| p.err(span, format!("{what}: `{text}` is not a number")))
    };
    let one_value = |what: &str| -> Result<(&str, (usize, usize)), RecipeError> {
        if let Some((k, _, span)) = named.first() {
            return Err(p.err(
                *span,
                format!("{name} takes one value, `{name}({what})`, not `{k}=`"),
            ));
        }
        match positional[..] {
            [one] => Ok(one),
            [] => Err(p.err(whole, format!("{name} needs a value: `{name}({what})`"))),
            [_, (_, span), ..] => Err(p.err(span, format!("{name} takes one value"))),
        }
    };
    let none = || -> Result<(), RecipeError> {
        match (positional.first(), named.first()) {
            (Some((_, span)), _) | (_, Some((_, _, span))) => {
                Err(p.err(*span, format!("{name} takes no parameters")))
            }
            _ => Ok(()),
        }
    };
    let effect = match name {
        "brightness" => {
            let (v, s) = one_value("C")?;
            Effect::Brightness {
                c: i32::try_from(integer(p, v, s, "C")?)
                    .map_err(|_| p.err(s, "C is out of range"))?,
            }
        }
        "contrast" => {
            let (v, s) = one_value("C")?;
            Effect::Contrast {
                c: number(v, s, "C")?,
            }
        }
        "saturation" => {
            let (v, s) = one_value("C")?;
            Effect::Saturation {
                c: number(v, s, "C")?,
            }
        }
        "rotate" => {
            let (v, s) = one_value("DEG")?;
            Effect::Rotate {
                deg: number(v, s, "DEG")?,
            }
        }
        "equalize" => {
            none()?;
            Effect::Equalize
        }
        "sharpen" => {
            none()?;
            Effect::Sharpen
        }
        "blur" => {
            none()?;
            Effect::Blur
        }
        "light" => parse_light(p, &args, whole)?,
        other => {
            return Err(p.err(
                name_span,
                format!("unknown effect `{other}` (known: {})", EFFECTS.join(", ")),
            ));
        }
    };
    validate(&effect).map_err(|m| p.err(whole, m))?;
    Ok(effect)
}

impl fmt::Display for Effect {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Effect::Brightness { c } => write!(f, "brightness({c})"),
            Effect::Contrast { c } => write!(f, "contrast({c})"),
            Effect::Saturation { c } => write!(f, "saturation({c})"),
            Effect::Rotate { deg } => write!(f, "rotate({deg})"),
            Effect::Equalize | Effect::Sharpen | Effect::Blur => f.write_str(self.name()),
            Effect::Light(l) => {
                write!(
                    f,
                    "light(shape={}, cx={}, cy={}, size={}, peak={}, sign={}",
                    l.shape.as_str(),
                    l.cx,
                    l.cy,
                    l.size,
                    l.peak,
                    if l.sign > 0 { "+1" } else { "-1" }
                )?;
                if l.flipped {
                    f.write_str(", flipped=true")?;
                }
                f.write_str(")")
            }
        }
    }
}

impl fmt::Display for Recipe {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, e) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{e}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = "brightness(-50); light(shape=circle, cx=100, cy=60, size=40, peak=160, sign=-1); rotate(115)";

    #[test]
    fn parses_the_cli_example() {
        let r = Recipe::parse(EXAMPLE).unwrap();
        assert_eq!(r.0.len(), 3);
        assert_eq!(r.0[0], Effect::Brightness { c: -50 });
        assert_eq!(r.to_string(), EXAMPLE);
        assert_eq!(Recipe::from_json(&r.to_json()).unwrap(), r);
        assert!(
            r.to_json().starts_with(
                r#"[{"effect":"brightness","c":-50.0},{"effect":"light","shape":"circle""#
            ),
            "{}",
            r.to_json()
        );
    }

    #[test]
    fn brightness_is_written_as_a_float_and_read_from_either_form() {
        let want = Recipe(vec![Effect::Brightness { c: -50 }]);
        assert_eq!(want.to_json(), r#"[{"effect":"brightness","c":-50.0}]"#);
        for text in [
            r#"[{"effect":"brightness","c":-50}]"#,
            r#"[{"effect":"brightness","c":-50.0}]"#,
        ] {
            assert_eq!(Recipe::from_json(text).unwrap(), want, "{text}");
        }
        let err = Recipe::from_json(r#"[{"effect":"brightness","c":1.5}]"#)
            .unwrap_err()
            .to_string();
        assert!(err.contains("1.5 is not an integer"), "{err}");
        assert!(Recipe::from_json(r#"[{"effect":"brightness","c":1e12}]"#).is_err());
    }

    #[test]
    fn text_and_json_round_trip_for_every_effect() {
        let text = "brightness(75); contrast(0.55); equalize; sharpen; blur; saturation(1.3); rotate(-12.5); light(shape=trapezoid, cx=-3, cy=0, size=15, peak=100, sign=+1, flipped=true); light(shape=square, cx=511, cy=127, size=40, peak=5, sign=-1)";
        let r = Recipe::parse(text).unwrap();
        assert_eq!(r.to_string(), text);
        assert_eq!(Recipe::parse(&r.to_string()).unwrap(), r);
        assert_eq!(Recipe::from_json(&r.to_json()).unwrap(), r);
        assert_eq!(Recipe::parse("").unwrap(), Recipe::default());
        assert_eq!(Recipe::parse(" blur ; ").unwrap().0, vec![Effect::Blur]);
    }

    #[test]
    fn errors_point_at_the_offending_part() {
        let err = |t: &str| Recipe::parse(t).unwrap_err();
        let e = err("brightness(-50); blurr");
        assert_eq!(&e.text[e.span.0..e.span.1], "blurr");
        assert!(
            e.to_string().contains("unknown effect `blurr`") && e.to_string().contains("column 18"),
            "{e}"
        );
        let e = err("light(shape=circle, cx=1, cy=2, size=0, peak=100, sign=1)");
        assert_eq!(&e.text[e.span.0..e.span.1], "size=0");
        let e = err("light(shape=circle, cx=1, cy=2, size=20, peak=4, sign=1)");
        assert_eq!(&e.text[e.span.0..e.span.1], "peak=4");
        let e = err("light(shape=circle, cx=1, size=20, peak=100, sign=1)");
        assert!(e.message.contains("`cy=`"), "{e}");
        let e = err("light(shape=oval, cx=1, cy=1, size=20, peak=100, sign=1)");
        assert_eq!(&e.text[e.span.0..e.span.1], "shape=oval");
        let e = err("light(shape=circle, cx=1, cy=1, size=20, peak=100, sign=2)");
        assert!(e.message.contains("sign"));
        let e = err("light(shape=circle, cx=1, cy=1, size=20, peak=100, sign=1, colour=red)");
        assert!(e.message.contains("unknown parameter `colour`"));
        assert!(err("brightness()").message.contains("needs a value"));
        assert!(err("brightness(x)").message.contains("not a whole number"));
        assert!(err("brightness(1, 2)").message.contains("one value"));
        assert!(err("contrast(-1)").message.contains("positive"));
        assert!(err("blur(3)").message.contains("no parameters"));
        assert!(err("rotate(10").message.contains("missing `)`"));
        assert!(err("blur;; sharpen").message.contains("empty effect"));
        assert!(
            Recipe::from_json(r#"[{"effect":"blurr"}]"#)
                .unwrap_err()
                .to_string()
                .contains("unknown variant")
        );
        assert!(Recipe::from_json(r#"[{"effect":"light","shape":"circle","cx":1,"cy":1,"size":0,"peak":100,"sign":1,"flipped":false}]"#).unwrap_err().to_string().contains("size"));
    }
}
