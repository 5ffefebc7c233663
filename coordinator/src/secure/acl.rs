//! Zenoh access control generated from the adjacency matrix, by certificate common name:
//! ship i may publish only its own state, liveliness and events, subscribe only to its
//! in-neighbours' states, the control key, the coordinator's sea-area pictures and the
//! coordinator's liveliness, and query
//! only the map and its own status; only the coordinator may publish control messages.
//! The same rules go on the router and on every agent, so a peer mesh enforces them too.

use serde_json::{json, Value};
use shared::control::graph::{Graph, ShipId};
use shared::protocol::keys::Keys;

/// Common name of the coordinator's certificate.
pub const COORDINATOR_CN: &str = "coordinator";
/// Common name of the read-only certificate for tools (watch.py, a viewer).
pub const OBSERVER_CN: &str = "observer";

/// Common name of ship `id`'s certificate.
pub fn ship_cn(id: ShipId) -> String {
    format!("ship-{id}")
}

const ALL_MESSAGES: [&str; 9] = [
    "put",
    "delete",
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

/// What travels towards a remote node, other than data: declarations, queries, replies
/// and liveliness. Allowed on the run's keys towards every member of the fleet, so that
/// routes form; what a ship may receive is bounded by the puts allowed towards it.
const EGRESS_CONTROL_PLANE: [&str; 7] = [
    "declare_subscriber",
    "query",
    "declare_queryable",
    "reply",
    "liveliness_token",
    "declare_liveliness_subscriber",
    "liveliness_query",
];

fn rule(id: &str, flow: &str, messages: &[&str], keys: Vec<String>) -> Value {
    json!({
        "id": id,
        "messages": messages,
        "flows": [flow],
        "permission": "allow",
        "key_exprs": keys,
    })
}

/// The `access_control` section of every zenoh configuration of the run.
pub fn access_control(keys: &Keys, graph: &Graph) -> Value {
    let mut rules = fixed_rules(&keys.all());
    let mut subjects = vec![
        json!({ "id": "coordinator", "cert_common_names": [COORDINATOR_CN] }),
        json!({ "id": "observer", "cert_common_names": [OBSERVER_CN] }),
    ];
    let mut policies = vec![
        json!({ "rules": ["coordinator-in", "coordinator-out"], "subjects": ["coordinator"] }),
        json!({ "rules": ["observer-in", "observer-out"], "subjects": ["observer"] }),
    ];
    for id in 1..=graph.ships() as ShipId {
        let cn = ship_cn(id);
        rules.extend(ship_rules(keys, graph, id));
        subjects.push(json!({ "id": cn, "cert_common_names": [cn] }));
        let names: Vec<String> = SHIP_RULES.iter().map(|w| format!("{cn}-{w}")).collect();
        policies.push(json!({ "rules": names, "subjects": [cn] }));
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The rules of the coordinator and the observer, over all of the run's keys `all`.
fn fixed_rules(all: &str) -> Vec<Value> {
    let everything = || vec![all.to_string()];
    vec![
        rule("coordinator-in", "ingress", &ALL_MESSAGES, everything()),
        rule("coordinator-out", "egress", &ALL_MESSAGES, everything()),
        // An observer hears everything and says nothing.
        rule(
            "observer-in",
            "ingress",
            &[
                "declare_subscriber",
                "declare_liveliness_subscriber",
                "liveliness_query",
            ],
            everything(),
        ),
        rule(
            "observer-out",
            "egress",
            &["put", "reply", "liveliness_token"],
            everything(),
        ),
    ]
}

/// The names of a ship's rules after its common name, in the order of [`ship_rules`].
const SHIP_RULES: [&str; 8] = [
    "publish",
    "alive",
    "record",
    "subscribe",
    "watch",
    "ask",
    "hear",
    "routes",
];

/// Ship `id`'s rules, named `<cn>-<what>` with `what` from [`SHIP_RULES`], in that order.
fn ship_rules(keys: &Keys, graph: &Graph, id: ShipId) -> [Value; 8] {
    let cn = ship_cn(id);
    let heard: Vec<ShipId> = graph.in_links(id).iter().map(|(j, _)| *j).collect();
    let mut subscribe: Vec<String> = heard.iter().map(|j| keys.state(*j)).collect();
    subscribe.push(keys.control());
    // The coordinator's sea-area pictures, for sensing (only the coordinator puts there).
    subscribe.push(keys.all_sea());
    let mut watch: Vec<String> = heard.iter().map(|j| keys.alive(*j)).collect();
    watch.push(keys.coordinator_alive());
    let towards = subscribe.clone();
    let r = |what: &str| format!("{cn}-{what}");
    [
        rule(
            &r("publish"),
            "ingress",
            &["put"],
            vec![keys.state(id), keys.events(id)],
        ),
        rule(
            &r("alive"),
            "ingress",
            &["liveliness_token"],
            vec![keys.alive(id)],
        ),
        rule(
            &r("record"),
            "ingress",
            &["declare_queryable", "reply"],
            vec![keys.record(id)],
        ),
        rule(
            &r("subscribe"),
            "ingress",
            &["declare_subscriber"],
            subscribe,
        ),
        rule(
            &r("watch"),
            "ingress",
            &["declare_liveliness_subscriber", "liveliness_query"],
            watch,
        ),
        rule(
            &r("ask"),
            "ingress",
            &["query"],
            vec![keys.map(), keys.status(id)],
        ),
        rule(&r("hear"), "egress", &["put"], towards),
        rule(
            &r("routes"),
            "egress",
            &EGRESS_CONTROL_PLANE,
            vec![keys.all()],
        ),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain() -> (Keys, Graph) {
        // Follower 1 hears the leader 3, follower 2 hears follower 1.
        let g = Graph::new(&[
            vec![0.0, 0.0, 1.0],
            vec![1.0, 0.0, 0.0],
            vec![0.0, 0.0, 0.0],
        ])
        .unwrap();
        (Keys::new("shoal", "r").unwrap(), g)
    }

    fn rules_of<'a>(acl: &'a Value, id: &str) -> &'a Value {
        (acl["rules"].as_array().unwrap().iter())
            .find(|r| r["id"] == id)
            .unwrap_or_else(|| panic!("no rule {id}"))
    }

    #[test]
    fn a_ship_may_publish_only_its_own_keys_and_hear_only_its_in_neighbours() {
        let (k, g) = chain();
        let acl = access_control(&k, &g);
        assert_eq!(acl["default_permission"], "deny");
        assert_eq!(
            rules_of(&acl, "ship-2-publish")["key_exprs"],
            json!(["shoal/r/ship/2/state", "shoal/r/events/2"])
        );
        assert_eq!(
            rules_of(&acl, "ship-2-subscribe")["key_exprs"],
            json!(["shoal/r/ship/1/state", "shoal/r/control", "shoal/r/sea/*"])
        );
        assert_eq!(
            rules_of(&acl, "ship-2-hear")["key_exprs"],
            json!(["shoal/r/ship/1/state", "shoal/r/control", "shoal/r/sea/*"])
        );
        // The leader hears nobody: only the control key (and the sea keys, which it ignores).
        assert_eq!(
            rules_of(&acl, "ship-3-subscribe")["key_exprs"],
            json!(["shoal/r/control", "shoal/r/sea/*"])
        );
        // Only the coordinator's subject may put on the control key.
        for r in acl["rules"].as_array().unwrap() {
            let ingress = r["flows"] == json!(["ingress"]);
            let puts = r["messages"].as_array().unwrap().contains(&json!("put"));
            let control = (r["key_exprs"].as_array().unwrap().iter())
                .any(|k| k == "shoal/r/control" || k == "shoal/r/**");
            if ingress && puts && control {
                assert_eq!(r["id"], "coordinator-in");
            }
        }
        let subjects = acl["subjects"].to_string();
        assert!(subjects.contains("\"ship-1\"") && subjects.contains("\"coordinator\""));
    }

    #[test]
    fn the_acl_is_a_valid_zenoh_configuration_section() {
        let (k, g) = chain();
        let mut c = zenoh::Config::default();
        c.insert_json5("access_control", &access_control(&k, &g).to_string())
            .expect("zenoh accepts the section");
    }
}
