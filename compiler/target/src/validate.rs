//! Rejects physically impossible or self-contradictory descriptions before any cost is computed,
//! so every helper on [`Target`] can rely on non-zero clocks, bandwidths and block sizes.

use crate::{Fp16Support, Target, TargetError};

type Check = Result<(), TargetError>;

fn positive_u64(t: &str, field: &'static str, v: u64) -> Check {
    if v == 0 {
        return Err(TargetError::invalid(t, field, v, "must be greater than 0"));
    }
    Ok(())
}

fn positive_f64(t: &str, field: &'static str, v: f64) -> Check {
    if !(v.is_finite() && v > 0.0) {
        return Err(TargetError::invalid(
            t,
            field,
            v,
            "must be a finite number greater than 0",
        ));
    }
    Ok(())
}

fn non_negative_f64(t: &str, field: &'static str, v: f64) -> Check {
    if !(v.is_finite() && v >= 0.0) {
        return Err(TargetError::invalid(
            t,
            field,
            v,
            "must be a finite number >= 0",
        ));
    }
    Ok(())
}

fn usable_within(t: &str, field: &'static str, usable: u64, size: u64) -> Check {
    positive_u64(t, field, usable)?;
    if usable > size {
        return Err(TargetError::invalid(
            t,
            field,
            usable,
            format!("usable bytes exceed the physical size of {size} bytes"),
        ));
    }
    Ok(())
}

/// Checks every invariant the helpers rely on.
pub(crate) fn validate(target: &Target) -> Check {
    let t = target.name.as_str();
    if t.is_empty() {
        return Err(TargetError::invalid(
            "<unnamed>",
            "name",
            "\"\"",
            "must not be empty",
        ));
    }

    // Clocks.
    if target.clocks.points.is_empty() {
        return Err(TargetError::invalid(
            t,
            "clocks.points",
            "[]",
            "needs at least one operating point",
        ));
    }
    for p in &target.clocks.points {
        positive_u64(t, "clocks.points.cluster_hz", p.cluster_hz)?;
        positive_u64(t, "clocks.points.fabric_hz", p.fabric_hz)?;
        positive_f64(t, "clocks.points.voltage_v", p.voltage_v)?;
    }
    for (i, p) in target.clocks.points.iter().enumerate() {
        if target.clocks.points[..i].iter().any(|q| q.name == p.name) {
            return Err(TargetError::invalid(
                t,
                "clocks.points.name",
                &p.name,
                "appears twice",
            ));
        }
    }
    if !target
        .clocks
        .points
        .iter()
        .any(|p| p.name == target.clocks.default_point)
    {
        return Err(TargetError::invalid(
            t,
            "clocks.default_point",
            &target.clocks.default_point,
            "names no entry of clocks.points",
        ));
    }

    // Memories.
    let m = &target.memory;
    positive_u64(t, "memory.l1.size_bytes", m.l1.size_bytes)?;
    usable_within(
        t,
        "memory.l1.usable_bytes",
        m.l1.usable_bytes,
        m.l1.size_bytes,
    )?;
    positive_u64(t, "memory.l1.banks", m.l1.banks.into())?;
    positive_u64(
        t,
        "memory.l1.bank_width_bytes",
        m.l1.bank_width_bytes.into(),
    )?;
    positive_u64(t, "memory.l2.size_bytes", m.l2.size_bytes)?;
    usable_within(
        t,
        "memory.l2.usable_bytes",
        m.l2.usable_bytes,
        m.l2.size_bytes,
    )?;
    positive_u64(t, "memory.l3.size_bytes", m.l3.size_bytes)?;
    if m.l1.size_bytes > m.l2.size_bytes {
        return Err(TargetError::invalid(
            t,
            "memory.l1.size_bytes",
            m.l1.size_bytes,
            format!("L1 larger than L2 ({} bytes)", m.l2.size_bytes),
        ));
    }

    // DMA.
    let d = &target.dma;
    positive_f64(t, "dma.cluster.bytes_per_cycle", d.cluster.bytes_per_cycle)?;
    positive_u64(t, "dma.cluster.transfer_ids", d.cluster.transfer_ids.into())?;
    positive_u64(
        t,
        "dma.cluster.max_bytes_per_transfer",
        d.cluster.max_bytes_per_transfer,
    )?;
    positive_u64(
        t,
        "dma.l3.bandwidth_bytes_per_s",
        d.l3.bandwidth_bytes_per_s,
    )?;

    // Cluster.
    let c = &target.cluster;
    positive_u64(t, "cluster.workers", c.workers.into())?;
    positive_u64(t, "cluster.simd_int8_lanes", c.simd_int8_lanes.into())?;
    let k = &c.int8;
    positive_u64(
        t,
        "cluster.int8.conv_step_cycles",
        k.conv_step_cycles.into(),
    )?;
    positive_u64(t, "cluster.int8.conv_step_macs", k.conv_step_macs.into())?;
    non_negative_f64(
        t,
        "cluster.int8.im2col_cycles_per_byte",
        k.im2col_cycles_per_byte,
    )?;
    positive_u64(t, "cluster.int8.fc_step_cycles", k.fc_step_cycles.into())?;
    positive_u64(t, "cluster.int8.fc_step_macs", k.fc_step_macs.into())?;
    positive_f64(
        t,
        "cluster.int8.pool_cycles_per_4_elems",
        k.pool_cycles_per_4_elems,
    )?;
    positive_f64(t, "cluster.int8.add_cycles_per_elem", k.add_cycles_per_elem)?;
    let f = &c.fp16;
    match f.support {
        Fp16Support::Hardware => {
            positive_u64(t, "cluster.fpu_count", c.fpu_count.into())?;
            positive_u64(t, "cluster.simd_fp16_lanes", c.simd_fp16_lanes.into())?;
            positive_f64(
                t,
                "cluster.fp16.macs_per_cycle_per_core",
                f.macs_per_cycle_per_core,
            )?;
            positive_u64(
                t,
                "cluster.fp16.softmax_cycles_per_elem",
                f.softmax_cycles_per_elem.into(),
            )?;
            // Workers cannot retire more fp16 MACs than the shared FPU lanes provide.
            let lanes_per_core =
                f64::from(c.fpu_count) * f64::from(c.simd_fp16_lanes) / f64::from(c.workers);
            if f.macs_per_cycle_per_core > lanes_per_core {
                return Err(TargetError::invalid(
                    t,
                    "cluster.fp16.macs_per_cycle_per_core",
                    f.macs_per_cycle_per_core,
                    format!(
                        "exceeds the {lanes_per_core} FPU lanes per worker given by fpu_count x simd_fp16_lanes / workers"
                    ),
                ));
            }
        }
        Fp16Support::Unavailable => {
            if c.fpu_count != 0 {
                return Err(TargetError::invalid(
                    t,
                    "cluster.fpu_count",
                    c.fpu_count,
                    "fp16.support = \"unavailable\" requires fpu_count = 0",
                ));
            }
            if f.macs_per_cycle_per_core != 0.0 || f.softmax_cycles_per_elem != 0 {
                return Err(TargetError::invalid(
                    t,
                    "cluster.fp16",
                    "non-zero cost",
                    "fp16 costs must be 0 when fp16.support = \"unavailable\"",
                ));
            }
        }
    }

    // NE16.
    if let Some(n) = &target.ne16 {
        if n.modes.is_empty() {
            return Err(TargetError::invalid(
                t,
                "ne16.modes",
                "[]",
                "needs at least one mode",
            ));
        }
        if n.strides.is_empty() || n.strides.iter().any(|&s| s != 1 && s != 2) {
            return Err(TargetError::invalid(
                t,
                "ne16.strides",
                format!("{:?}", n.strides),
                "must list strides among 1 and 2",
            ));
        }
        positive_u64(t, "ne16.input_channel_block", n.input_channel_block.into())?;
        positive_u64(
            t,
            "ne16.output_channel_block",
            n.output_channel_block.into(),
        )?;
        positive_u64(
            t,
            "ne16.depthwise_channel_block",
            n.depthwise_channel_block.into(),
        )?;
        positive_u64(t, "ne16.subtile_out", n.subtile_out.into())?;
        if n.subtile_in < n.subtile_out + 2 {
            return Err(TargetError::invalid(
                t,
                "ne16.subtile_in",
                n.subtile_in,
                "a 3x3 filter needs subtile_in >= subtile_out + 2",
            ));
        }
        positive_u64(t, "ne16.memory_port_bits", n.memory_port_bits.into())?;
        if n.weight_bits_min == 0 || n.weight_bits_min > n.weight_bits_max || n.weight_bits_max > 8
        {
            return Err(TargetError::invalid(
                t,
                "ne16.weight_bits_min",
                format!("{}..={}", n.weight_bits_min, n.weight_bits_max),
                "weight bit range must satisfy 1 <= min <= max <= 8",
            ));
        }
        for (field, list) in [
            ("ne16.input_bits", &n.input_bits),
            ("ne16.output_bits", &n.output_bits),
            ("ne16.scale_bits", &n.scale_bits),
        ] {
            if list.is_empty() || list.iter().any(|&b| b == 0 || b % 8 != 0 || b > 32) {
                return Err(TargetError::invalid(
                    t,
                    field,
                    format!("{list:?}"),
                    "must be a non-empty list of 8, 16 or 32",
                ));
            }
        }
        if !n.scale_bits.contains(&n.default_scale_bits) {
            return Err(TargetError::invalid(
                t,
                "ne16.default_scale_bits",
                n.default_scale_bits,
                "is not listed in ne16.scale_bits",
            ));
        }
        if !n.input_bits.contains(&8) || !n.output_bits.contains(&8) {
            return Err(TargetError::invalid(
                t,
                "ne16.input_bits",
                format!("{:?} / {:?}", n.input_bits, n.output_bits),
                "the 8-bit default used by ne16_conv_cycles must be supported",
            ));
        }
        positive_u64(t, "ne16.job_slots", n.job_slots.into())?;
        positive_u64(
            t,
            "ne16.cycles.normquant_multipliers",
            n.cycles.normquant_multipliers.into(),
        )?;
        positive_u64(t, "ne16.cycles.bias_adders", n.cycles.bias_adders.into())?;
        positive_u64(t, "ne16.cycles.shift_units", n.cycles.shift_units.into())?;
    } else if target.power.ne16_active_mw != 0.0 {
        return Err(TargetError::invalid(
            t,
            "power.ne16_active_mw",
            target.power.ne16_active_mw,
            "references an NE16, but the target has no [ne16] section",
        ));
    }

    // Power.
    let p = &target.power;
    non_negative_f64(t, "power.idle_mw", p.idle_mw)?;
    non_negative_f64(t, "power.cluster_active_mw", p.cluster_active_mw)?;
    non_negative_f64(t, "power.ne16_active_mw", p.ne16_active_mw)?;
    non_negative_f64(t, "power.l3_active_mw", p.l3_active_mw)?;
    Ok(())
}
