//! Named options: every option the API takes as a string ("earth", "tangent", "drawn", …) is
//! parsed here, in the core, into the enum of the module it belongs to. The bindings pass the
//! string and the name of the field it came from, so every message names both.

use crate::error::{CoreError, Result};

/// An enum whose values have fixed names.
pub trait Choice: Sized + Copy + PartialEq + 'static {
    /// Every accepted name with its value, in the order messages list them.
    const CHOICES: &'static [(&'static str, Self)];
    /// Whether names are matched ignoring ASCII case (bodies and fixed coordinates are, as
    /// they always were; the other options are exact).
    const IGNORE_CASE: bool = false;

    /// The value named `name`; the error names `field`, the accepted names and the value.
    fn parse(field: &str, name: &str) -> Result<Self> {
        let found = Self::CHOICES.iter().find(|(n, _)| {
            if Self::IGNORE_CASE {
                n.eq_ignore_ascii_case(name)
            } else {
                *n == name
            }
        });
        found.map(|&(_, v)| v).ok_or_else(|| {
            CoreError::InvalidInput(format!("{field} must be {}, got {name:?}", Self::listed()))
        })
    }

    /// The name of this value.
    fn name(self) -> &'static str {
        Self::CHOICES
            .iter()
            .find(|(_, v)| *v == self)
            .map_or("?", |(n, _)| n)
    }

    /// "'a', 'b' or 'c'".
    fn listed() -> String {
        let names: Vec<String> = Self::CHOICES
            .iter()
            .map(|(n, _)| format!("'{n}'"))
            .collect();
        match names.split_last() {
            Some((last, rest)) if !rest.is_empty() => format!("{} or {last}", rest.join(", ")),
            Some((last, _)) => last.clone(),
            None => String::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dynamics::Body;
    use crate::sensing::noise::NoiseMode;

    #[test]
    fn parse_names_the_field_the_choices_and_the_value() {
        assert_eq!(
            NoiseMode::parse("noise_mode", "tangent"),
            Ok(NoiseMode::Tangent)
        );
        let e = NoiseMode::parse("noise_mode", "Tangent").unwrap_err();
        assert_eq!(
            e.to_string(),
            "noise_mode must be 'additive' or 'tangent', got \"Tangent\""
        );
        // Bodies ignore case, as the event builders always did.
        assert_eq!(Body::parse("body", "MOON"), Ok(Body::Moon));
        let e = Body::parse("los_bias_body", "sun").unwrap_err();
        assert_eq!(
            e.to_string(),
            "los_bias_body must be 'earth' or 'moon', got \"sun\""
        );
    }
}
