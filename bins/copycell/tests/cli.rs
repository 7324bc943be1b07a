//! The `copycell` command line on its own: help, bad configuration, and operator commands
//! when no cell runs. (The supervisor with its processes is tested in `tests/`.)
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::process::Command;

use cell_harness::TestCell;

fn copycell() -> Command {
    Command::new(env!("CARGO_BIN_EXE_copycell"))
}

#[test]
fn help_lists_every_subcommand() {
    let out = copycell().arg("--help").output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    for sub in ["up", "pause", "resume", "cancel", "recover", "stop"] {
        assert!(text.contains(sub), "{text}");
    }
}

#[test]
fn a_bad_configuration_exits_2_naming_file_and_key() {
    let cell = TestCell::new();
    let broken = cell.dir.join("broken.toml");
    let text = std::fs::read_to_string(&cell.config_path).unwrap().replace("[cell]", "[cell]\ncolour = \"blue\"");
    std::fs::write(&broken, text).unwrap();
    let out = copycell().arg("up").arg("--config").arg(&broken).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("broken.toml") && err.contains("cell.colour") && err.contains("unknown field"), "{err}");
    let out = copycell().arg("up").arg("--config").arg(cell.dir.join("missing.toml")).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
}

#[test]
fn operator_commands_without_a_cell_exit_3() {
    let cell = TestCell::new();
    for command in ["pause", "resume", "cancel", "recover", "stop"] {
        let out = cell
            .command("copycell")
            .arg(command)
            .arg("--config")
            .arg(&cell.config_path)
            .arg("--timeout-ms")
            .arg("200")
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert_eq!(out.status.code(), Some(3), "{command}: {text}");
        assert!(text.contains("no cell is running"), "{text}");
    }
}
