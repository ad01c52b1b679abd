//! Times KSI assignment + fusion and mask encoding: `cargo run --release -p ksi-semantic --example ksi_bench`.

fn main() {
    print!("{}", ksi_semantic::bench::bench_assign_fuse(2000, 1280, 720, 20, 51));
}
