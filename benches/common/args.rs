//! The benches' command-line flags: a value that does not parse, or that
//! the bench cannot use, stops the run with what is wanted rather than
//! running another configuration under the flag's name.

/// The value after a flag (`usage` is the flag and its value's name), if
/// the flag is given; a value that does not parse or `ok` refuses exits
/// with 2 and says what is wanted.
pub fn flag<T: std::str::FromStr>(
    args: &[String],
    usage: &str,
    wanted: &str,
    ok: impl Fn(&T) -> bool,
) -> Option<T> {
    let name = usage.split(' ').next().unwrap_or(usage);
    let i = args.iter().position(|a| a == name)?;
    match args.get(i + 1).and_then(|v| v.parse::<T>().ok()) {
        Some(v) if ok(&v) => Some(v),
        _ => {
            eprintln!("{usage}: {wanted}");
            std::process::exit(2);
        }
    }
}
