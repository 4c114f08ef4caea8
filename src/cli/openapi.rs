//! `culdesac openapi`: prints the OpenAPI document the server serves at
//! `/openapi.json` (regenerate the snapshot with
//! `cargo run -- openapi > openapi/openapi.json`).

use std::io::Write;
use std::process::ExitCode;

use anyhow::Result;

pub fn openapi() -> Result<ExitCode> {
    std::io::stdout().write_all(culdesac::api::openapi_json().as_bytes())?;
    Ok(ExitCode::SUCCESS)
}
