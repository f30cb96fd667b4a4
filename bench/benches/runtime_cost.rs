//! The runtime's own cost per frame: the scheduler with five `null` cores (a backend that
//! answers at once), 2000 frames of 640x480 from one camera.
//!
//! `cargo bench -p harrier-runtime --bench runtime_cost`

use criterion::{criterion_group, criterion_main, Criterion, Throughput};

use harrier_bench::measure;
use harrier_runtime::backend::SoftwareBackend;

fn cost(c: &mut Criterion) {
    let mut g = c.benchmark_group("runtime_cost");
    g.sample_size(10);
    const N: u64 = 2000;
    g.throughput(Throughput::Elements(N));
    g.bench_function("null x5, 640x480, 2000 frames", |b| {
        b.iter(|| measure(&SoftwareBackend::null(), 5, 1, N, 640, 480))
    });
    g.bench_function("null x5, 5 cameras 640x480, 2000 frames", |b| {
        b.iter(|| measure(&SoftwareBackend::null(), 5, 5, N, 640, 480))
    });
    g.finish();
}

criterion_group!(benches, cost);
criterion_main!(benches);
