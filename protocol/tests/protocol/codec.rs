//! The codec: bit-exact floats, version and finiteness checks, schemas for every type.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use protocol::{
    decode, encode, schemas, ArmCommand, DecodeError, Forecast, Header, LinearRecursion,
    VehicleState, MAX_RECURSION_ORDER, MESSAGE_TYPES, SCHEMA_VERSION,
};

fn header() -> Header {
    Header {
        schema: SCHEMA_VERSION,
        k: 7,
        stamp_ns: 350_000_000,
        source: "sim".into(),
        incarnation: 42,
        seq: 7,
    }
}

#[test]
fn floats_survive_the_wire_bit_for_bit() {
    let awkward = [
        0.1 + 0.2,
        1.0 / 3.0,
        -2.220446049250313e-16,
        1e-308,
        123456.789e10,
        -0.0,
    ];
    let cmd = ArmCommand {
        header: header(),
        qdot_rad_s: awkward,
    };
    let back: ArmCommand = decode(&encode(&cmd)).expect("decodes");
    for (a, b) in awkward.iter().zip(back.qdot_rad_s) {
        assert_eq!(a.to_bits(), b.to_bits());
    }
    assert_eq!(back, cmd);
}

#[test]
fn bad_payloads_are_classified() {
    assert!(matches!(
        decode::<ArmCommand>(b"not json"),
        Err(DecodeError::Malformed(_))
    ));
    assert!(matches!(
        decode::<ArmCommand>(b"{}"),
        Err(DecodeError::Malformed(_))
    ));
    let mut cmd = ArmCommand {
        header: header(),
        qdot_rad_s: [0.0; 6],
    };
    cmd.header.schema = SCHEMA_VERSION + 1;
    assert_eq!(
        decode::<ArmCommand>(&encode(&cmd)),
        Err(DecodeError::SchemaVersion {
            got: SCHEMA_VERSION + 1
        })
    );
    let text = String::from_utf8(encode(&ArmCommand {
        header: header(),
        qdot_rad_s: [0.0; 6],
    }))
    .unwrap();
    let overflow = text.replacen("0.0", "1e999", 1);
    assert!(
        decode::<ArmCommand>(overflow.as_bytes()).is_err(),
        "{overflow}"
    );
    let nan = text.replacen("0.0", "NaN", 1);
    assert!(decode::<ArmCommand>(nan.as_bytes()).is_err());
    let f = Forecast {
        header: header(),
        model: "ar2".into(),
        start_step: 3,
        dt_secs: 0.05,
        steps: vec![],
        recursion: None,
    };
    assert!(matches!(
        decode::<Forecast>(&encode(&f)),
        Err(DecodeError::Invalid(_))
    ));
    // A forecast's model: the wrong number of coefficients, an order of 0 or beyond the
    // bound, a non-finite coefficient are refused with the whole forecast.
    let with = |order: u32, coefficients: Vec<f64>| Forecast {
        steps: vec![[0.1; 6]; 3],
        recursion: Some(LinearRecursion {
            order,
            coefficients,
            fit_step: 2,
            periods_steps: None,
        }),
        ..f.clone()
    };
    assert!(decode::<Forecast>(&encode(&with(2, vec![0.5; 12]))).is_ok());
    for (order, n) in [(2, 11), (3, 12), (0, 0), (MAX_RECURSION_ORDER + 1, 6 * 65)] {
        let e = decode::<Forecast>(&encode(&with(order, vec![0.5; n]))).unwrap_err();
        assert!(
            matches!(e, DecodeError::Invalid(_)),
            "order {order}, {n}: {e}"
        );
    }
    // A multi-rate model (mrP): six periods of at least a step, four estimators per axis.
    let multi = |periods: Vec<f64>, n: usize| Forecast {
        steps: vec![[0.1; 6]; 3],
        recursion: Some(LinearRecursion {
            order: 4,
            coefficients: vec![0.25; n],
            fit_step: 2,
            periods_steps: Some(periods),
        }),
        ..f.clone()
    };
    let good = multi(vec![4.0, 4.0, 4.0, 1.0, 1.0, 1.0], 6 * 4 * 4);
    assert_eq!(decode::<Forecast>(&encode(&good)).unwrap(), good);
    for (periods, n) in [
        (vec![4.0; 6], 6 * 4),
        (vec![4.0; 5], 6 * 4 * 4),
        (vec![0.5, 4.0, 4.0, 1.0, 1.0, 1.0], 6 * 4 * 4),
        (vec![f64::NAN; 6], 6 * 4 * 4),
    ] {
        let e = decode::<Forecast>(&encode(&multi(periods.clone(), n))).unwrap_err();
        assert!(
            matches!(e, DecodeError::Invalid(_) | DecodeError::Malformed(_)),
            "{periods:?}, {n}: {e}"
        );
    }
    let mut inf = vec![0.5; 12];
    inf[7] = f64::INFINITY;
    let text_inf = String::from_utf8(encode(&with(2, inf))).unwrap();
    assert!(
        decode::<Forecast>(text_inf.as_bytes()).is_err(),
        "{text_inf}"
    );
    let big = String::from_utf8(encode(&with(2, vec![0.5; 12])))
        .unwrap()
        .replacen("0.5", "1e999", 1);
    assert!(decode::<Forecast>(big.as_bytes()).is_err(), "{big}");
    let extra = text.replacen("{", "{\"surprise\":1,", 1);
    assert!(matches!(
        decode::<ArmCommand>(extra.as_bytes()),
        Err(DecodeError::Malformed(_))
    ));
}

#[test]
fn every_type_has_a_json_schema_that_names_its_fields() {
    let all = schemas();
    assert_eq!(all.len(), MESSAGE_TYPES.len());
    assert_eq!(all.len(), 19);
    for (name, schema) in &all {
        let props = schema["properties"]
            .as_object()
            .unwrap_or_else(|| panic!("{name}: {schema}"));
        assert!(props.contains_key("header"), "{name}");
    }
    let vs = all
        .iter()
        .find(|(n, _)| *n == "VehicleState")
        .expect("present");
    assert!(vs.1["properties"]
        .as_object()
        .expect("obj")
        .contains_key("q_rad"));
    // A decoded message's fields match its schema's properties.
    let state = VehicleState {
        header: header(),
        t_secs: 0.35,
        q_rad: [0.0; 6],
        vehicle_position_m: [0.0; 3],
        vehicle_rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        vehicle_eta: [0.0; 6],
        arm_stopped: false,
    };
    let value: serde_json::Value = serde_json::from_slice(&encode(&state)).expect("json");
    let mut fields: Vec<&String> = value.as_object().expect("obj").keys().collect();
    let mut props: Vec<&String> = vs.1["properties"]
        .as_object()
        .expect("obj")
        .keys()
        .collect();
    fields.sort();
    props.sort();
    assert_eq!(fields, props);
}
