//! Encoding and decoding stored trajectory chunks (issue 17,
//! `culdesac::store::codec`).
//!
//! The chunks are the stored chunks of the navigator's runs in the paper's
//! nine built-in worlds, seed 1 (every full 256-sample chunk of them). Per
//! chunk and sample (throughput elements are samples):
//!
//! - `ndjson`: the text form alone (`serde_json` per sample), what a chunk
//!   was before issue 17 and what every read now prints again;
//! - `encode`: samples → stored bytes (columns + zstd), on the simulation's
//!   thread;
//! - `to_ndjson`: stored bytes → the served text, on every read;
//! - `to_samples`: stored bytes → samples (the plot).
//!
//! `cargo bench --bench codec` takes about a minute.

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use culdesac::builtin;
use culdesac::jobs::CHUNK_SAMPLES;
use culdesac::nav::ControllerConfig;
use culdesac::sim::{DEFAULT_MAX_STEPS, Sample, run_episode};
use culdesac::store::codec;
use std::hint::black_box;
use std::time::Duration;

fn chunks() -> Vec<Vec<Sample>> {
    let mut out = Vec::new();
    for spec in builtin::all() {
        let scenario = spec.build().expect("valid");
        let mut samples: Vec<Sample> = Vec::new();
        run_episode(
            &scenario,
            ControllerConfig::default().instantiate().as_mut(),
            1,
            DEFAULT_MAX_STEPS,
            &mut samples,
        );
        out.extend(samples.chunks_exact(CHUNK_SAMPLES).map(<[Sample]>::to_vec));
    }
    out
}

fn bench(c: &mut Criterion) {
    let chunks = chunks();
    let stored: Vec<Vec<u8>> = chunks.iter().map(|c| codec::encode(c)).collect();
    let samples = (chunks.len() * CHUNK_SAMPLES) as u64;
    let text: usize = chunks.iter().map(|c| codec::ndjson(c).len()).sum();
    let bytes: usize = stored.iter().map(Vec::len).sum();
    println!(
        "{} chunks, {samples} samples: text {:.1} B/sample, stored {:.2} B/sample ({:.1}x)",
        chunks.len(),
        text as f64 / samples as f64,
        bytes as f64 / samples as f64,
        text as f64 / bytes as f64
    );
    let mut g = c.benchmark_group("codec");
    g.sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(4))
        .throughput(Throughput::Elements(samples));
    g.bench_function("ndjson", |b| {
        b.iter(|| {
            for chunk in &chunks {
                black_box(codec::ndjson(black_box(chunk)));
            }
        })
    });
    g.bench_function("encode", |b| {
        b.iter(|| {
            for chunk in &chunks {
                black_box(codec::encode(black_box(chunk)));
            }
        })
    });
    g.bench_function("to_ndjson", |b| {
        b.iter(|| {
            for chunk in &stored {
                black_box(codec::to_ndjson(black_box(chunk)).expect("decodes"));
            }
        })
    });
    g.bench_function("to_samples", |b| {
        b.iter(|| {
            for chunk in &stored {
                black_box(codec::to_samples(black_box(chunk)).expect("decodes"));
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
