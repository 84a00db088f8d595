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

/// The hint for starting the selected remote predictor `id` on the topside host.
pub fn remote_hint(opts: &UpOptions, id: &str) -> String {
    // The endpoint a topside host connects to (an unspecified address: this host's).
    let listen = opts.child_connect.first().map_or_else(
        || "tcp/<onboard host>:7447".to_string(),
        |e| {
            e.replace("0.0.0.0", "<onboard host>")
                .replace("[::]", "<onboard host>")
        },
    );
    match &opts.secure {
        None => format!(
            "start it on the topside host: auvms predictor --model ar2 --id {id} --mode \
             client --connect {listen} --robot {} (and --listen tcp/0.0.0.0:7447 here)",
            opts.robot
        ),
        Some(dir) => format!(
            "start it on the topside host: auvms predictor --model ar2 --id {id} --mode \
             client --connect {listen} --robot {} --secure DIR, DIR holding ca.pem and \
             predictor-{id}.pem/.key from {} (and --listen tls/0.0.0.0:7447 here)",
            opts.robot,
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
