//! `intercept-planner`: the server (`serve`, the main job), its container health check, and the
//! command-line tools over the same core.

use clap::Parser;

#[tokio::main]
async fn main() {
    let cli = intercept_planner::cli::Cli::parse();
    match intercept_planner::cli::run(cli).await {
        Ok(code) => std::process::exit(code),
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1)
        }
    }
}
