//! `--threads`, one flag for every command that simulates: 1 to 1,024 threads, all cores when
//! it is not given.

/// Most threads a command takes (a pool of more only costs memory).
pub const MAX_THREADS: usize = 1024;

/// The `--threads` flag.
#[derive(clap::Args, Clone, Copy, Debug)]
pub struct Threads {
    /// Threads (1 to 1,024; default: all cores).
    #[arg(long = "threads", value_name = "N")]
    threads: Option<usize>,
}

impl Threads {
    /// One thread.
    pub fn one() -> Self {
        Self { threads: Some(1) }
    }

    /// The thread count asked for (checked to lie in 1 to [`MAX_THREADS`]), or all cores.
    pub fn count(&self) -> anyhow::Result<usize> {
        match self.threads {
            Some(n) => {
                anyhow::ensure!(
                    (1..=MAX_THREADS).contains(&n),
                    "--threads: expected 1 to {MAX_THREADS}, got {n}"
                );
                Ok(n)
            }
            None => Ok(std::thread::available_parallelism().map_or(1, |n| n.get())),
        }
    }
}
