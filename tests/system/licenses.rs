//! Every dependency's licence allows this project's (MIT OR Apache-2.0): each package's SPDX
//! expression, as `cargo metadata` reports it, must be satisfiable from the allowlist.

#![allow(clippy::expect_used, clippy::unwrap_used)]

use crate::common;

use std::process::Command;

/// Licences compatible with distributing auvms under MIT OR Apache-2.0: permissive ones, and
/// MPL-2.0, a file-level copyleft whose unmodified files may be part of a larger work under
/// other terms (MPL-2.0 section 3.3). It comes in through zenoh (zenoh-util -> shellexpand ->
/// dirs -> dirs-sys -> option-ext); a change to an MPL-2.0 crate's own files would have to be
/// published under MPL-2.0.
///
/// CDLA-Permissive-2.0 (Community Data License Agreement, Permissive 2.0), a permissive licence
/// for data: it may be used, modified and shared, results from it under any terms, and only the
/// data itself, when shared, must come with the licence text. It covers webpki-roots (Mozilla's
/// list of public root CAs, as data), which zenoh's TLS transport (`transport_tls`, the secure
/// tether) brings in: zenoh-link-tls -> webpki-roots. auvms distributes no modified copy of
/// that list. A secure session trusts the project CA for the peers it accepts; when it
/// connects, zenoh also trusts those public roots for the server, whose common name then names
/// no role of the key table, so the access control denies it everything.
const ALLOWED: [&str; 14] = [
    "MPL-2.0",
    "CDLA-Permissive-2.0",
    "MIT",
    "Apache-2.0",
    "BSD-2-Clause",
    "BSD-3-Clause",
    "ISC",
    "Zlib",
    "0BSD",
    "BSL-1.0",
    "Unlicense",
    "CC0-1.0",
    "Unicode-3.0",
    "Unicode-DFS-2016",
];

/// Licence exceptions that only add permissions.
const ALLOWED_EXCEPTIONS: [&str; 1] = ["LLVM-exception"];

#[derive(Debug)]
enum Expr {
    Id(String),
    With(String, String),
    And(Box<Expr>, Box<Expr>),
    Or(Box<Expr>, Box<Expr>),
}

fn tokens(s: &str) -> Vec<String> {
    s.replace('(', " ( ")
        .replace(')', " ) ")
        .replace('/', " OR ")
        .split_whitespace()
        .map(str::to_string)
        .collect()
}

/// SPDX precedence: WITH binds tightest, then AND, then OR.
fn parse_or(t: &[String], i: &mut usize) -> Result<Expr, String> {
    let mut left = parse_and(t, i)?;
    while t.get(*i).is_some_and(|x| x == "OR") {
        *i += 1;
        left = Expr::Or(Box::new(left), Box::new(parse_and(t, i)?));
    }
    Ok(left)
}

fn parse_and(t: &[String], i: &mut usize) -> Result<Expr, String> {
    let mut left = parse_atom(t, i)?;
    while t.get(*i).is_some_and(|x| x == "AND") {
        *i += 1;
        left = Expr::And(Box::new(left), Box::new(parse_atom(t, i)?));
    }
    Ok(left)
}

fn parse_atom(t: &[String], i: &mut usize) -> Result<Expr, String> {
    let tok = t.get(*i).ok_or("unexpected end")?.clone();
    *i += 1;
    if tok == "(" {
        let e = parse_or(t, i)?;
        if t.get(*i).map(String::as_str) != Some(")") {
            return Err("missing )".into());
        }
        *i += 1;
        return Ok(e);
    }
    if t.get(*i).is_some_and(|x| x == "WITH") {
        let exc = t.get(*i + 1).ok_or("WITH without exception")?.clone();
        *i += 2;
        return Ok(Expr::With(tok, exc));
    }
    Ok(Expr::Id(tok))
}

fn allowed(e: &Expr) -> bool {
    match e {
        Expr::Id(id) => ALLOWED.contains(&id.as_str()),
        Expr::With(id, exc) => {
            ALLOWED.contains(&id.as_str()) && ALLOWED_EXCEPTIONS.contains(&exc.as_str())
        }
        Expr::And(a, b) => allowed(a) && allowed(b),
        Expr::Or(a, b) => allowed(a) || allowed(b),
    }
}

fn check(expr: &str) -> Result<bool, String> {
    let t = tokens(expr);
    let mut i = 0;
    let e = parse_or(&t, &mut i)?;
    if i != t.len() {
        return Err(format!("trailing tokens in '{expr}'"));
    }
    Ok(allowed(&e))
}

#[test]
fn the_expression_checker_can_fail() {
    let _any = common::parallel();
    assert_eq!(check("MIT OR Apache-2.0"), Ok(true));
    assert_eq!(check("(MIT OR Apache-2.0) AND Unicode-3.0"), Ok(true));
    assert_eq!(check("Apache-2.0 WITH LLVM-exception OR MIT"), Ok(true));
    assert_eq!(check("MIT/Apache-2.0"), Ok(true));
    assert_eq!(check("GPL-2.0"), Ok(false));
    assert_eq!(check("MIT AND GPL-3.0-only"), Ok(false));
    assert_eq!(check("GPL-2.0 OR LGPL-2.1-or-later"), Ok(false));
    assert!(check("(MIT").is_err());
}

#[test]
fn every_dependency_licence_is_allowed() {
    let _any = common::parallel();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--locked"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("json");
    let mut bad = Vec::new();
    let packages = meta["packages"].as_array().expect("packages");
    for p in packages {
        let name = p["name"].as_str().unwrap_or("?");
        let version = p["version"].as_str().unwrap_or("?");
        match p["license"].as_str() {
            None => bad.push(format!("{name} {version}: no SPDX licence expression")),
            Some(l) => match check(l) {
                Ok(true) => {}
                Ok(false) => bad.push(format!("{name} {version}: '{l}' is not allowed")),
                Err(e) => bad.push(format!("{name} {version}: cannot parse '{l}': {e}")),
            },
        }
    }
    println!("{} packages checked", packages.len());
    assert!(bad.is_empty(), "licences not allowed:\n{}", bad.join("\n"));
}
