//! The `assur` command line.

mod cli;

fn main() {
    // A closed stdout (`assur run … | head`) ends the program quietly, as for other command
    // line tools, instead of a panic on the failed write.
    #[cfg(unix)]
    // SAFETY: restoring the default disposition of SIGPIPE before any thread starts.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    std::process::exit(cli::main());
}
