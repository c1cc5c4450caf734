fn main() {
    eprintln!("windhover-sitl: not yet implemented");
}
