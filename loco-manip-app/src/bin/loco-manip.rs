//! The `loco-manip` command line (SCENARIOS.md).

fn main() {
    eprintln!("loco-manip: not built yet");
    std::process::exit(1);
}
