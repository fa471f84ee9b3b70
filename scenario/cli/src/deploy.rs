//! `driftfleet deploy`: what a deployment's routers and certificates are made from, out of
//! the scenario's fleet: the identities to make certificates for, and the access-control
//! rules a router enforces (driftfleet_runtime::acl).

use std::path::{Path, PathBuf};

use anyhow::Context;
use clap::{Args, Subcommand};
use driftfleet_mission::in_memory;

use crate::flags::by_flag;
use crate::net::{Net, NetArgs};

#[derive(Subcommand)]
pub enum DeployCommand {
    /// Write the access-control rules and size filters a router enforces for the scenario's
    /// fleet (JSON5: `driftfleet router --certs DIR --acl FILE`, or paste its sections into
    /// a zenohd configuration). Deny by default; docs/security.md has what each may do.
    Acl(AclArgs),
    /// The identities of the scenario's fleet, one a line: the names to make certificates
    /// for (deploy/certs/make-certs.sh DIR $(driftfleet deploy identities …)).
    Identities(IdentitiesArgs),
}

#[derive(Args)]
pub struct AclArgs {
    #[command(flatten)]
    net: NetArgs,
    /// Where to write the rules.
    #[arg(long, value_name = "FILE.json5")]
    out: PathBuf,
}

#[derive(Args)]
pub struct IdentitiesArgs {
    #[command(flatten)]
    net: NetArgs,
}

pub fn run(c: DeployCommand) -> anyhow::Result<()> {
    match c {
        DeployCommand::Acl(a) => {
            let net = a.net.resolve()?;
            let identities = write_rules(&net, &a.out)?;
            println!(
                "wrote the access control of run `{}` ({identities} identities) to {}",
                net.keys.run(),
                a.out.display()
            );
        }
        DeployCommand::Identities(a) => {
            let net = a.net.resolve()?;
            for id in fleet(&net)?.1 {
                println!("{id}");
            }
        }
    }
    Ok(())
}

/// The run's agents and its identities.
fn fleet(net: &Net) -> anyhow::Result<(Vec<driftfleet_wire::AgentId>, Vec<String>)> {
    let agents = in_memory::agent_ids(&net.truth, &net.cfg).map_err(by_flag)?;
    let ids = driftfleet_runtime::acl::identities(&agents, &net.cfg.external_drifters);
    Ok((agents, ids))
}

/// The router's rules for the run, written to `path`; how many identities they name.
pub(crate) fn write_rules(net: &Net, path: &Path) -> anyhow::Result<usize> {
    let (agents, ids) = fleet(net)?;
    let rules = driftfleet_runtime::acl::router_rules(
        &net.keys,
        &agents,
        &net.cfg.external_drifters,
        driftfleet_runtime::limits::frame_cap(&net.cfg, &net.truth),
    );
    crate::ensure_parent(path)?;
    let text = format!(
        "// Access control for driftfleet run `{}`, made by `driftfleet deploy acl` from its fleet.\n{}\n",
        net.keys.run(),
        serde_json::to_string_pretty(&rules)?
    );
    std::fs::write(path, text).with_context(|| format!("writing {}", path.display()))?;
    Ok(ids.len())
}
