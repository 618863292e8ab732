//! The `[network]` table resolved into a [`Topology`]: the LCL filter's
//! quantities in SI or per unit on the converter's bases, each one way only
//! (as the grid's impedance, `c_g_f` or `c_g_pu`).

use super::spec::{NetworkSpec, TopologyName};
use super::{one_way, OneWay, ScenarioError};
use crate::plant::{LclParams, Topology};
use gfm_firmware::Design;
use std::path::Path;

/// One LCL quantity: its SI field, its per-unit field, the SI unit and
/// the SI value of 1 pu.
struct Quantity {
    si: &'static str,
    pu: &'static str,
    unit: &'static str,
    si_per_pu: f64,
}

/// The topology `spec` describes. Errors name the field as written
/// (`network.c_f_pu` when C_f was given in per unit).
pub(super) fn resolve_network(
    spec: &NetworkSpec,
    path: &Path,
    design: &Design<f64>,
) -> Result<Topology, ScenarioError> {
    let err = |field: &str, reason: String| {
        ScenarioError::invalid(path, format!("network.{field}"), reason)
    };
    let (z_base, omega) = (design.bases.z_ohm, design.bases.omega_rad_s);
    let q = |si, pu, unit, si_per_pu| Quantity {
        si,
        pu,
        unit,
        si_per_pu,
    };
    let quantities = [
        (
            q("c_f_f", "c_f_pu", "[F]", 1.0 / (omega * z_base)),
            spec.c_f_f,
            spec.c_f_pu,
        ),
        (
            q("r_d_ohm", "r_d_pu", "[ohm]", z_base),
            spec.r_d_ohm,
            spec.r_d_pu,
        ),
        (
            q("l_fg_h", "l_fg_pu", "[H]", z_base / omega),
            spec.l_fg_h,
            spec.l_fg_pu,
        ),
        (
            q("r_fg_ohm", "r_fg_pu", "[ohm]", z_base),
            spec.r_fg_ohm,
            spec.r_fg_pu,
        ),
    ];
    if spec.topology.unwrap_or_default() == TopologyName::L {
        if let Some((q, si, _)) = quantities
            .iter()
            .find(|(_, si, pu)| si.is_some() || pu.is_some())
        {
            let field = if si.is_some() { q.si } else { q.pu };
            return Err(err(
                field,
                "is a field of the LCL filter: give `topology = \"lcl\"` or remove it".into(),
            ));
        }
        return Ok(Topology::L);
    }
    let mut v = [0.0; 4];
    for (k, (q, si, pu)) in quantities.iter().enumerate() {
        v[k] = match one_way((q.si, *si), (q.pu, *pu), &err)? {
            OneWay::Si(x) => x,
            OneWay::Alternative(x) => x * q.si_per_pu,
            OneWay::Neither => {
                return Err(err(
                    q.si,
                    format!("missing: give `{}` {} or `{}`", q.si, q.unit, q.pu),
                ))
            }
        };
    }
    let topology = Topology::Lcl(LclParams {
        c_f_f: v[0],
        r_d_ohm: v[1],
        l_fg_h: v[2],
        r_fg_ohm: v[3],
    });
    topology.validate().map_err(|e| {
        // The field the user wrote: the per-unit one if that was given.
        let field = quantities
            .iter()
            .find(|(q, ..)| e.field() == Some(q.si))
            .map_or(
                "topology",
                |(q, si, _)| if si.is_some() { q.si } else { q.pu },
            );
        err(field, e.to_string())
    })?;
    Ok(topology)
}
