fn main() {
    println!("culdesac {}", env!("CARGO_PKG_VERSION"));
}
