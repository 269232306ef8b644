//! The bounds of the MPC wire types: `input_bounds` and `move_bounds` per channel, `output_bounds`
//! per output with the output's options, as one type ([`MpcBounds`]), and their slack penalties.

use std::borrow::Cow;

use std::fmt;

use serde::de::{Error as _, MapAccess, SeqAccess, Visitor};
use serde::{Deserialize, Deserializer, Serialize};
use utoipa::openapi::schema::{
    AdditionalProperties, Object, ObjectBuilder, OneOfBuilder, RefBuilder, Schema, SchemaType, Type,
};
use utoipa::openapi::RefOr;
use utoipa::{PartialSchema, ToSchema};

/// Slack penalties of soft output bounds: `l1 Σ ε + l2 Σ ε²`, one slack per output.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, ToSchema, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MpcSoft {
    /// Linear weight (>= 0).
    #[schema(minimum = 0)]
    pub l1: f64,
    /// Quadratic weight (> 0).
    #[schema(exclusive_minimum = 0)]
    pub l2: f64,
}

/// Bounds with `null` entries unbounded: per channel (`input_bounds`, `move_bounds`: `MpcBounds`,
/// `OUTPUT = false`) or per output with the output's options (`output_bounds`:
/// [`MpcOutputBounds`]). One type for both uses; what tells them apart is written out here, as
/// the derives cannot: [`Deserialize`] admits the two output-only fields for output bounds and
/// refuses every other field as `deny_unknown_fields` does (the same errors, listing the fields
/// of the use), and [`ToSchema`] publishes the two schemas `MpcBounds` and `MpcOutputBounds`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct MpcBounds<const OUTPUT: bool = false> {
    /// Lower bound per channel (output).
    pub min: Vec<Option<f64>>,
    /// Upper bound per channel (output).
    pub max: Vec<Option<f64>>,
    /// Output bounds only: bound `y − r` (the error against the predicted reference) instead of
    /// `y`; default false.
    #[serde(skip_serializing_if = "channel_field::<OUTPUT, _>")]
    pub relative_to_reference: Option<bool>,
    /// Output bounds only: soft bounds with these slack penalties; absent: hard bounds.
    #[serde(skip_serializing_if = "channel_field::<OUTPUT, _>")]
    pub soft: Option<MpcSoft>,
}

/// Bounds on the predicted output over the whole prediction horizon (`output_bounds`).
pub type MpcOutputBounds = MpcBounds<true>;

impl<const OUTPUT: bool> MpcBounds<OUTPUT> {
    /// `min` and `max` without the output's options.
    pub fn new(min: Vec<Option<f64>>, max: Vec<Option<f64>>) -> Self {
        MpcBounds {
            min,
            max,
            relative_to_reference: None,
            soft: None,
        }
    }

    /// The schema's name.
    const NAME: &'static str = if OUTPUT {
        "MpcOutputBounds"
    } else {
        "MpcBounds"
    };

    /// The fields of this use.
    const FIELDS: &'static [&'static str] = if OUTPUT {
        &["min", "max", "relative_to_reference", "soft"]
    } else {
        &["min", "max"]
    };
}

/// Channel bounds never write the output-only fields; output bounds always do (`null` when
/// absent).
fn channel_field<const OUTPUT: bool, T>(_: &Option<T>) -> bool {
    !OUTPUT
}

impl<'de, const OUTPUT: bool> Deserialize<'de> for MpcBounds<OUTPUT> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_struct(Self::NAME, Self::FIELDS, BoundsVisitor::<OUTPUT>)
    }
}

/// What serde's derive with `deny_unknown_fields` does for a struct of [`MpcBounds::FIELDS`]
/// (the output-only ones optional): a map, or a sequence in field order.
struct BoundsVisitor<const OUTPUT: bool>;

/// A field name of this use; any other is refused while the key is read, as the derive's field
/// identifier does (so that the error's path names the key).
struct Field<const OUTPUT: bool>(&'static str);

impl<'de, const OUTPUT: bool> Deserialize<'de> for Field<OUTPUT> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let key = String::deserialize(d)?;
        let fields = MpcBounds::<OUTPUT>::FIELDS;
        match fields.iter().find(|f| **f == key) {
            Some(field) => Ok(Field(field)),
            None => Err(D::Error::unknown_field(&key, fields)),
        }
    }
}

impl<'de, const OUTPUT: bool> Visitor<'de> for BoundsVisitor<OUTPUT> {
    type Value = MpcBounds<OUTPUT>;

    fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
        write!(f, "struct {}", MpcBounds::<OUTPUT>::NAME)
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        let expected = format!(
            "struct {} with {} elements",
            MpcBounds::<OUTPUT>::NAME,
            MpcBounds::<OUTPUT>::FIELDS.len()
        );
        let min = seq
            .next_element()?
            .ok_or_else(|| A::Error::invalid_length(0, &expected.as_str()))?;
        let max = seq
            .next_element()?
            .ok_or_else(|| A::Error::invalid_length(1, &expected.as_str()))?;
        let mut b = MpcBounds::new(min, max);
        if OUTPUT {
            b.relative_to_reference = seq.next_element()?.flatten();
            b.soft = seq.next_element()?.flatten();
        }
        Ok(b)
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
        let (mut min, mut max) = (None, None);
        let (mut relative, mut soft) = (None, None);
        while let Some(Field::<OUTPUT>(field)) = map.next_key()? {
            let seen = match field {
                "min" => min.is_some(),
                "max" => max.is_some(),
                "relative_to_reference" => relative.is_some(),
                _ => soft.is_some(),
            };
            if seen {
                return Err(A::Error::duplicate_field(field));
            }
            match field {
                "min" => min = Some(map.next_value()?),
                "max" => max = Some(map.next_value()?),
                "relative_to_reference" => relative = Some(map.next_value()?),
                _ => soft = Some(map.next_value()?),
            }
        }
        Ok(MpcBounds {
            min: min.ok_or_else(|| A::Error::missing_field("min"))?,
            max: max.ok_or_else(|| A::Error::missing_field("max"))?,
            relative_to_reference: relative.flatten(),
            soft: soft.flatten(),
        })
    }
}

impl<const OUTPUT: bool> PartialSchema for MpcBounds<OUTPUT> {
    fn schema() -> RefOr<Schema> {
        let (what, per) = if OUTPUT {
            (
                "Bounds on the predicted output over the whole prediction horizon.",
                "output",
            )
        } else {
            (
                "Bounds per channel; `null` entries are unbounded.",
                "channel",
            )
        };
        let side = |which: &str| {
            utoipa::schema!(Vec<Option<f64>>).description(Some(format!("{which} bound per {per}.")))
        };
        let mut object = ObjectBuilder::new()
            .description(Some(what))
            .property("min", side("Lower"))
            .required("min")
            .property("max", side("Upper"))
            .required("max")
            .additional_properties(Some(AdditionalProperties::FreeForm(false)));
        if OUTPUT {
            object = object
                .property(
                    "relative_to_reference",
                    ObjectBuilder::new()
                        .schema_type(SchemaType::from_iter([Type::Boolean, Type::Null]))
                        .description(Some(
                            "Bound `y − r` (the error against the predicted reference) instead of `y`; default false.",
                        )),
                )
                .property(
                    "soft",
                    OneOfBuilder::new()
                        .item(
                            RefBuilder::new()
                                .ref_location_from_schema_name(MpcSoft::name())
                                .description(Some(
                                    "Soft bounds with these slack penalties; absent: hard bounds.",
                                )),
                        )
                        .item(Object::with_type(Type::Null)),
                );
        }
        RefOr::T(Schema::Object(object.build()))
    }
}

impl<const OUTPUT: bool> ToSchema for MpcBounds<OUTPUT> {
    fn name() -> Cow<'static, str> {
        Cow::Borrowed(if OUTPUT {
            "MpcOutputBounds"
        } else {
            "MpcBounds"
        })
    }

    fn schemas(schemas: &mut Vec<(String, RefOr<Schema>)>) {
        if OUTPUT {
            schemas.push((MpcSoft::name().into(), MpcSoft::schema()));
            <MpcSoft as ToSchema>::schemas(schemas);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::de::DeserializeOwned;

    /// What serde's derive with `deny_unknown_fields` gives for structs of the fields of the two
    /// uses, under the same names: [`MpcBounds`]' hand-written `Deserialize` must match it, error
    /// for error.
    mod derived {
        use super::MpcSoft;
        use serde::Deserialize;

        #[derive(Debug, Deserialize, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub(super) struct MpcBounds {
            pub(super) min: Vec<Option<f64>>,
            pub(super) max: Vec<Option<f64>>,
        }

        #[derive(Debug, Deserialize, PartialEq)]
        #[serde(deny_unknown_fields)]
        pub(super) struct MpcOutputBounds {
            pub(super) min: Vec<Option<f64>>,
            pub(super) max: Vec<Option<f64>>,
            #[serde(default)]
            pub(super) relative_to_reference: Option<bool>,
            #[serde(default)]
            pub(super) soft: Option<MpcSoft>,
        }
    }

    /// The value, or the path and message of the error.
    fn parse<T: DeserializeOwned>(json: &str) -> Result<T, (String, String)> {
        let mut de = serde_json::Deserializer::from_str(json);
        serde_path_to_error::deserialize(&mut de)
            .map_err(|e| (e.path().to_string(), e.into_inner().to_string()))
    }

    const BODIES: [&str; 12] = [
        r#"{"min": [-1.0, null], "max": [1.0, 2.0]}"#,
        r#"{"max": [1.0], "min": [0.5]}"#,
        r#"{"min": [-1.0], "max": [1.0], "soft": {"l1": 1.0, "l2": 2.0}}"#,
        r#"{"min": [-1.0], "max": [1.0], "relative_to_reference": true, "soft": null}"#,
        r#"{"min": [-1.0], "max": [1.0], "soft": {"l1": 1.0}}"#,
        r#"{"min": [-1.0], "max": [1.0], "foo": 1}"#,
        r#"{"max": [1.0]}"#,
        r#"{"min": "x", "max": [1.0]}"#,
        r#"{"min": [1.0], "min": [2.0], "max": [1.0]}"#,
        r#"[[-1.0], [1.0], true]"#,
        r#"[[-1.0]]"#,
        "5",
    ];

    #[test]
    fn both_uses_parse_as_the_derive_would() {
        for body in BODIES {
            let channel = parse::<MpcBounds>(body).map(|b| {
                assert!(b.relative_to_reference.is_none() && b.soft.is_none());
                derived::MpcBounds {
                    min: b.min,
                    max: b.max,
                }
            });
            assert_eq!(channel, parse::<derived::MpcBounds>(body), "{body}");
            let output = parse::<MpcOutputBounds>(body).map(|b| derived::MpcOutputBounds {
                min: b.min,
                max: b.max,
                relative_to_reference: b.relative_to_reference,
                soft: b.soft,
            });
            assert_eq!(output, parse::<derived::MpcOutputBounds>(body), "{body}");
        }
        // The output-only fields are unknown to channel bounds, at their own path.
        let (path, message) = parse::<MpcBounds>(BODIES[2]).unwrap_err();
        assert_eq!(path, "soft");
        assert!(
            message.starts_with("unknown field `soft`, expected `min` or `max`"),
            "{message}"
        );
    }

    #[test]
    fn channel_bounds_write_only_their_fields() {
        let channel =
            serde_json::to_value(MpcBounds::<false>::new(vec![Some(1.0)], vec![None])).unwrap();
        assert_eq!(channel, serde_json::json!({"min": [1.0], "max": [null]}));
        let output = serde_json::to_value(MpcOutputBounds::new(vec![None], vec![None])).unwrap();
        assert_eq!(
            output,
            serde_json::json!({"min": [null], "max": [null], "relative_to_reference": null, "soft": null})
        );
    }

    #[test]
    fn the_two_schemas_name_their_fields() {
        let keys = |s: RefOr<Schema>| {
            let v = serde_json::to_value(s).unwrap();
            assert_eq!(v["additionalProperties"], false);
            let mut k: Vec<String> = v["properties"]
                .as_object()
                .unwrap()
                .keys()
                .cloned()
                .collect();
            k.sort();
            k
        };
        assert_eq!(keys(MpcBounds::<false>::schema()), ["max", "min"]);
        assert_eq!(
            keys(MpcOutputBounds::schema()),
            ["max", "min", "relative_to_reference", "soft"]
        );
        assert_eq!(MpcBounds::<false>::name(), "MpcBounds");
        assert_eq!(MpcOutputBounds::name(), "MpcOutputBounds");
    }
}
