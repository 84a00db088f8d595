//! Endpoints: where the children connect, what is loopback, and what a topside host is told.

use super::UpOptions;

/// The host of an endpoint `proto/HOST:PORT` (brackets removed from an IPv6 address).
fn endpoint_host(endpoint: &str) -> &str {
    let addr = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    let addr = addr.split(['?', '#']).next().unwrap_or(addr);
    let host = addr.rsplit_once(':').map_or(addr, |(h, _)| h);
    host.trim_start_matches('[').trim_end_matches(']')
}

/// Whether an endpoint listens on loopback only (127.0.0.0/8, ::1, localhost).
pub fn is_loopback_endpoint(endpoint: &str) -> bool {
    let host = endpoint_host(endpoint);
    host == "localhost"
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The endpoint a child on this host connects to for one `up` listens on: an unspecified
/// address (0.0.0.0, ::) becomes 127.0.0.1, the name a certificate carries.
fn loopback_for_unspecified(endpoint: &str) -> String {
    let host = endpoint_host(endpoint);
    let unspecified = host
        .parse::<std::net::IpAddr>()
        .is_ok_and(|ip| ip.is_unspecified());
    match (unspecified, endpoint.split_once('/')) {
        (true, Some((proto, addr))) => {
            let port = addr.rsplit_once(':').map_or("", |(_, p)| p);
            format!("{proto}/127.0.0.1:{port}")
        }
        _ => endpoint.to_string(),
    }
}

/// The endpoints the children connect to: those `up` listens on (as seen from this host), or,
/// when `up` joins a system, the ones it connects to.
pub fn child_endpoints(listen: &[String], connect: &[String]) -> Vec<String> {
    if connect.is_empty() {
        listen.iter().map(|e| loopback_for_unspecified(e)).collect()
    } else {
        connect.to_vec()
    }
}

/// The name a topside host is told for this host, whose address on the tether `up` does not
/// know.
const ONBOARD_HOST: &str = "<onboard-host>";

/// The port of an endpoint `proto/HOST:PORT`.
fn endpoint_port(endpoint: &str) -> &str {
    let addr = endpoint.split(['?', '#']).next().unwrap_or(endpoint);
    addr.rsplit_once(':').map_or("", |(_, p)| p)
}

/// `endpoint` with its host replaced by `host`.
fn with_host(endpoint: &str, host: &str) -> String {
    let proto = endpoint.split_once('/').map_or("tcp", |(p, _)| p);
    format!("{proto}/{host}:{}", endpoint_port(endpoint))
}

/// Where a topside host connects to join the session, and, when up listens on loopback only
/// (so that no other host can join), the endpoint up must listen on instead: the first
/// endpoint up listens on beyond loopback (an unspecified address, 0.0.0.0 or ::, named
/// [`ONBOARD_HOST`]); else the system up joins; else the port up listens on, on this host.
fn topside_endpoint(opts: &UpOptions) -> (String, Option<String>) {
    let unspecified = |e: &str| {
        endpoint_host(e)
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_unspecified())
    };
    if let Some(e) = opts.listen.iter().find(|e| !is_loopback_endpoint(e)) {
        let e = if unspecified(e) {
            with_host(e, ONBOARD_HOST)
        } else {
            e.clone()
        };
        return (e, None);
    }
    if let Some(e) = opts.connect.first() {
        let e = if is_loopback_endpoint(e) {
            with_host(e, ONBOARD_HOST)
        } else {
            e.clone()
        };
        return (e, None);
    }
    let proto = if opts.secure.is_some() { "tls" } else { "tcp" };
    let port = opts.listen.first().map(|e| endpoint_port(e)).unwrap_or("");
    let port = if port.is_empty() || port == "0" {
        "7447"
    } else {
        port
    };
    let here = format!("{proto}/0.0.0.0:{port}");
    (format!("{proto}/{ONBOARD_HOST}:{port}"), Some(here))
}

/// The hint for starting the selected remote predictor `id` on the topside host: the endpoint
/// it connects to (the port up listens on, on an address the topside host reaches) and, when
/// up listens on loopback only, where up must listen instead.
pub fn remote_hint(opts: &UpOptions, id: &str) -> String {
    let (connect, listen_here) = topside_endpoint(opts);
    let mut notes = Vec::new();
    if connect.contains(ONBOARD_HOST) {
        notes.push(format!(
            "{ONBOARD_HOST}: this host's address as the topside host reaches it"
        ));
    }
    if let Some(here) = listen_here {
        notes.push(format!(
            "and --listen {here} here: up listens on loopback only"
        ));
    }
    let notes = if notes.is_empty() {
        String::new()
    } else {
        format!(" ({})", notes.join("; "))
    };
    let start = format!(
        "start it on the topside host: auvms predictor --model ar2 --id {id} --mode client \
         --connect {connect} --robot {}",
        opts.robot
    );
    match &opts.secure {
        None => format!("{start}{notes}"),
        Some(dir) => format!(
            "{start} --secure DIR, DIR holding ca.pem and predictor-{id}.pem/.key from {}{notes}",
            dir.display()
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_endpoints_and_the_address_children_connect_to() {
        assert!(is_loopback_endpoint("tcp/127.0.0.1:7447"));
        assert!(is_loopback_endpoint("tls/localhost:7447"));
        assert!(is_loopback_endpoint("tcp/[::1]:7447"));
        assert!(!is_loopback_endpoint("tcp/0.0.0.0:7447"));
        assert!(!is_loopback_endpoint("tls/10.0.0.1:7447"));
        assert_eq!(
            loopback_for_unspecified("tls/0.0.0.0:7447"),
            "tls/127.0.0.1:7447"
        );
        assert_eq!(
            loopback_for_unspecified("tcp/[::]:7447"),
            "tcp/127.0.0.1:7447"
        );
        assert_eq!(
            loopback_for_unspecified("tls/10.0.0.1:7447"),
            "tls/10.0.0.1:7447"
        );
    }
}
