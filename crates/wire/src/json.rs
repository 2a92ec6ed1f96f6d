//! How a request's JSON is read where serde's defaults and JSON Schema disagree.

/// Integer fields of a request as JSON Schema reads them: `11.0` is the integer 11 (a
/// client that holds every number as a double, JavaScript's, sends it so, and
/// `openapi.yaml`'s `type: integer` admits it), `11.5` is not.
pub mod integer {
    use serde::{Deserialize, Deserializer};

    pub fn option<'de, D, T>(d: D) -> Result<Option<T>, D::Error>
    where
        D: Deserializer<'de>,
        T: TryFrom<u64>,
    {
        use serde::de::Error;
        let Some(n) = Option::<serde_json::Number>::deserialize(d)? else {
            return Ok(None);
        };
        let whole = n.as_u64().or_else(|| {
            n.as_f64()
                .filter(|x| x.fract() == 0.0 && *x >= 0.0 && *x < 18_446_744_073_709_551_616.0)
                .map(|x| x as u64)
        });
        let v = whole
            .ok_or_else(|| D::Error::custom(format!("expected a whole number ≥ 0, got {n}")))?;
        T::try_from(v)
            .map(Some)
            .map_err(|_| D::Error::custom(format!("{n} is too large")))
    }

    #[cfg(test)]
    mod tests {
        #[derive(serde::Deserialize)]
        struct T {
            #[serde(default, deserialize_with = "super::option")]
            n: Option<u32>,
        }
        fn n(json: &str) -> Result<Option<u32>, String> {
            serde_json::from_str::<T>(json)
                .map(|t| t.n)
                .map_err(|e| e.to_string())
        }

        #[test]
        fn whole_doubles_are_integers_and_fractions_are_not() {
            assert_eq!(n(r#"{"n": 11}"#), Ok(Some(11)));
            assert_eq!(n(r#"{"n": 11.0}"#), Ok(Some(11)));
            assert_eq!(n(r#"{}"#), Ok(None));
            assert_eq!(n(r#"{"n": null}"#), Ok(None));
            assert!(n(r#"{"n": 11.5}"#)
                .expect_err("11.5")
                .contains("whole number"));
            assert!(n(r#"{"n": -1}"#).expect_err("-1").contains("whole number"));
            assert!(n(r#"{"n": 4294967296}"#)
                .expect_err("2^32")
                .contains("too large"));
            assert!(n(r#"{"n": "3"}"#).is_err());
        }
    }
}

/// Nested objects of a request as JSON Schema reads them: an object and nothing else. serde's
/// derived structs also take an array of their fields in order (`"placement": [null, null]`),
/// which `openapi.yaml` does not admit and no client means.
pub mod object {
    use std::marker::PhantomData;

    use serde::de::value::MapAccessDeserializer;
    use serde::de::{MapAccess, Visitor};
    use serde::{Deserialize, Deserializer};

    struct Map<T>(PhantomData<T>);

    impl<'de, T: Deserialize<'de>> Visitor<'de> for Map<T> {
        type Value = T;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON object")
        }
        fn visit_map<A: MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
            T::deserialize(MapAccessDeserializer::new(map))
        }
    }

    struct OptionMap<T>(PhantomData<T>);

    impl<'de, T: Deserialize<'de>> Visitor<'de> for OptionMap<T> {
        type Value = Option<T>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a JSON object or null")
        }
        fn visit_none<E>(self) -> Result<Option<T>, E> {
            Ok(None)
        }
        fn visit_unit<E>(self) -> Result<Option<T>, E> {
            Ok(None)
        }
        fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<Option<T>, D::Error> {
            required(d).map(Some)
        }
    }

    pub fn required<'de, D: Deserializer<'de>, T: Deserialize<'de>>(d: D) -> Result<T, D::Error> {
        d.deserialize_map(Map(PhantomData))
    }

    pub fn option<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<Option<T>, D::Error> {
        d.deserialize_option(OptionMap(PhantomData))
    }

    #[cfg(test)]
    mod tests {
        #[derive(Debug, Default, serde::Deserialize, PartialEq)]
        struct Inner {
            #[serde(default)]
            a: Option<u32>,
        }
        #[derive(Debug, serde::Deserialize)]
        struct T {
            #[serde(default, deserialize_with = "super::option")]
            o: Option<Inner>,
            #[serde(default, deserialize_with = "super::required")]
            r: Inner,
        }

        #[test]
        fn objects_pass_and_arrays_do_not() {
            let t: T = serde_json::from_str(r#"{"o": {"a": 1}, "r": {}}"#).expect("objects");
            assert_eq!(t.o, Some(Inner { a: Some(1) }));
            let t: T = serde_json::from_str(r#"{"o": null}"#).expect("null");
            assert_eq!((t.o, t.r), (None, Inner::default()));
            // Derived, these would be read as {a: null}.
            let e = serde_json::from_str::<T>(r#"{"o": [null]}"#).expect_err("array o");
            assert!(e.to_string().contains("a JSON object"), "{e}");
            let e = serde_json::from_str::<T>(r#"{"r": [null]}"#).expect_err("array r");
            assert!(e.to_string().contains("a JSON object"), "{e}");
        }
    }
}
