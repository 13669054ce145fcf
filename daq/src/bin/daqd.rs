//! daqd: for now, runs the paper's E2 in lockstep and prints its figures.
fn main() {
    let base = daq::Config::default();
    for e in daq::experiment::experiments() {
        let s = e.run(&base, |_| {}).unwrap();
        println!("{} {:?}", e.name, s);
    }
}
