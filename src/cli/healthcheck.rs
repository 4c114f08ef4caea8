//! `culdesac healthcheck`: exits 0 if the server at `--url` answers 200, else
//! 1 — for container HEALTHCHECKs in images without curl. Plain HTTP/1.1
//! over a TCP socket, so it needs no HTTP client library.

use std::io::{Read, Write};
use std::net::{TcpStream, ToSocketAddrs};
use std::process::ExitCode;
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::Args;

#[derive(Debug, Args)]
pub struct HealthcheckArgs {
    /// The URL to probe (http only). Default: `/readyz` on the address of
    /// `CULDESAC_LISTEN` (0.0.0.0 probed as 127.0.0.1), else 127.0.0.1:8080.
    #[arg(long, env = "CULDESAC_HEALTHCHECK_URL")]
    url: Option<String>,
    /// Give up after this many seconds.
    #[arg(long, default_value_t = 5)]
    timeout_secs: u64,
}

fn status_of(url: &str, timeout: Duration) -> Result<u16> {
    let rest = url
        .strip_prefix("http://")
        .context("only http:// URLs are supported")?;
    let (authority, path) = match rest.find('/') {
        Some(i) => (&rest[..i], &rest[i..]),
        None => (rest, "/"),
    };
    let addr = authority
        .to_socket_addrs()
        .with_context(|| format!("cannot resolve {authority}"))?
        .next()
        .with_context(|| format!("{authority} has no address"))?;
    let mut stream = TcpStream::connect_timeout(&addr, timeout)?;
    stream.set_read_timeout(Some(timeout))?;
    stream.set_write_timeout(Some(timeout))?;
    write!(
        stream,
        "GET {path} HTTP/1.1\r\nHost: {authority}\r\nConnection: close\r\n\r\n"
    )?;
    let mut head = [0u8; 64];
    let n = stream.read(&mut head)?;
    let line = String::from_utf8_lossy(&head[..n]);
    let Some(code) = line.split_whitespace().nth(1).and_then(|c| c.parse().ok()) else {
        bail!("not an HTTP answer: {line:?}");
    };
    Ok(code)
}

fn default_url() -> String {
    let listen = std::env::var("CULDESAC_LISTEN").unwrap_or_else(|_| "127.0.0.1:8080".into());
    let listen = listen
        .replace("0.0.0.0", "127.0.0.1")
        .replace("[::]", "[::1]");
    format!("http://{listen}/readyz")
}

pub fn healthcheck(args: HealthcheckArgs) -> Result<ExitCode> {
    let url = args.url.unwrap_or_else(default_url);
    match status_of(&url, Duration::from_secs(args.timeout_secs.max(1))) {
        Ok(200) => Ok(ExitCode::SUCCESS),
        Ok(code) => {
            eprintln!("culdesac: {url} answered {code}");
            Ok(ExitCode::FAILURE)
        }
        Err(e) => {
            eprintln!("culdesac: {url}: {e:#}");
            Ok(ExitCode::FAILURE)
        }
    }
}
