//! MCAP recordings read back with the mcap crate: the schema and channel Foxglove and
//! PlotJuggler need, one message per sample in order with the daemon's time, each message the
//! JSON the schema describes.

use std::io::Cursor;

use osif_client::csv::StateSink;
use osif_client::mcap::{McapWriter, SCHEMA_NAME, TOPIC, message, schema};
use osif_testkit::states::synthetic_probe_states;
use serde_json::Value;

fn recorded() -> Vec<u8> {
    let mut w = McapWriter::new(Cursor::new(Vec::new()), "memory").unwrap();
    for s in synthetic_probe_states() {
        w.write_state(&s).unwrap();
    }
    assert_eq!(w.rows(), 2000);
    w.finish().unwrap().into_inner()
}

#[test]
fn every_sample_is_one_json_message_on_the_state_topic_in_order() {
    let bytes = recorded();
    let states = synthetic_probe_states();
    let mut n = 0;
    for (m, s) in mcap::MessageStream::new(&bytes).unwrap().zip(&states) {
        let m = m.unwrap();
        assert_eq!(m.channel.topic, TOPIC);
        assert_eq!(m.channel.message_encoding, "json");
        let sch = m.channel.schema.as_ref().unwrap();
        assert_eq!(
            (sch.name.as_str(), sch.encoding.as_str()),
            (SCHEMA_NAME, "jsonschema")
        );
        assert_eq!(u64::from(m.sequence), s.seq);
        assert_eq!(m.log_time, (s.time_s * 1e9).round() as u64);
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        assert_eq!(v["seq"], s.seq);
        // serde_json's default float parser may be 1 ulp off (the writer is exact).
        let close = |a: &Value, b: f64| (a.as_f64().unwrap() - b).abs() <= 1e-12 * b.abs().max(1.0);
        assert!(close(&v["f_hat"], s.f_hat), "{} vs {}", v["f_hat"], s.f_hat);
        assert!(close(&v["alpha"], s.alpha));
        assert!(close(&v["f_ext_true_o"][2], s.f_ext_true_o[2]));
        assert!(close(&v["time_s"], s.time_s));
        // NaN is not JSON: an unlatched z_c is null.
        assert!(v["z_c"].is_null());
        n += 1;
    }
    assert_eq!(n, states.len());
}

#[test]
fn the_summary_indexes_the_messages_for_seeking_readers() {
    let bytes = recorded();
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let stats = summary.stats.unwrap();
    assert_eq!(stats.message_count, 2000);
    assert_eq!(stats.message_start_time, 10_000_000_000);
    assert_eq!(stats.message_end_time, 11_999_000_000);
    assert!(!summary.chunk_indexes.is_empty());
    assert!(
        summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd")
    );
    assert_eq!(summary.channels.len(), 1);
}

#[test]
fn every_message_has_exactly_the_schemas_properties_with_their_types() {
    let schema = schema();
    let props = schema["properties"].as_object().unwrap();
    for s in synthetic_probe_states().iter().step_by(250) {
        let m = message(s);
        let fields = m.as_object().unwrap();
        let mut names: Vec<_> = fields.keys().collect();
        let mut want: Vec<_> = props.keys().collect();
        names.sort();
        want.sort();
        assert_eq!(names, want);
        for (name, value) in fields {
            let types: Vec<&str> = match &props[name]["type"] {
                Value::String(t) => vec![t.as_str()],
                Value::Array(ts) => ts.iter().map(|t| t.as_str().unwrap()).collect(),
                t => panic!("{name}: type {t}"),
            };
            let got = match value {
                Value::Null => "null",
                Value::Bool(_) => "boolean",
                Value::Number(n) if n.is_u64() || n.is_i64() => "integer",
                Value::Number(_) => "number",
                Value::String(_) => "string",
                Value::Array(a) => {
                    assert_eq!(
                        a.len() as u64,
                        props[name]["maxItems"].as_u64().unwrap(),
                        "{name}"
                    );
                    "array"
                }
                Value::Object(_) => "object",
            };
            let ok = types.contains(&got) || (got == "integer" && types.contains(&"number"));
            assert!(ok, "{name}: {got} is not {types:?}");
        }
    }
}
