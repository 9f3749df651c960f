use clap::{Parser, Subcommand};

/// Ascent guidance of a TBCC vehicle over a Zenoh bus.
#[derive(Parser, Debug)]
#[command(name = "ascent", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Print the atmosphere and every model quantity at one flight condition, as JSON.
    Vehicle(ascent_launch::cmd_vehicle::VehicleArgs),
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Vehicle(args) => ascent_launch::cmd_vehicle::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
