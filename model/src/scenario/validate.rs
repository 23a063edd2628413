//! Physical validation of a scenario: every refusal names the field and what was expected.

use super::error::ScenarioError;
use super::schema::{Cooperation, FIGURE_NAMES, MAX_MESSAGE_BYTES, MAX_MRVS, MAX_NEIGHBOURS, Scenario};

/// The longest control delay (ticks): each MRV keeps that many commands in flight.
pub const MAX_DELAY_TICKS: u32 = 10_000;

/// The oldest observation a sensing delay may deliver (`delay_ticks + delay_jitter_ticks`):
/// each MRV keeps that many past observations, up to 64 neighbours each.
pub const MAX_SENSING_AGE_TICKS: u32 = 1_000;

struct Check<'a> {
    origin: &'a str,
}

impl Check<'_> {
    fn fail(&self, field: &str, value: impl std::fmt::Display, expected: &str) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.to_string(),
            field: field.to_string(),
            value: crate::text::shorten(&value.to_string()),
            expected: expected.to_string(),
        }
    }

    fn positive(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err(self.fail(field, v, "a finite number > 0")) }
    }

    fn non_negative(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() && v >= 0.0 { Ok(()) } else { Err(self.fail(field, v, "a finite number ≥ 0")) }
    }

    fn finite(&self, field: &str, v: f64) -> Result<(), ScenarioError> {
        if v.is_finite() { Ok(()) } else { Err(self.fail(field, v, "a finite number")) }
    }

    fn all<const N: usize>(
        &self,
        field: &str,
        vs: &[f64; N],
        f: fn(&Self, &str, f64) -> Result<(), ScenarioError>,
    ) -> Result<(), ScenarioError> {
        for (i, v) in vs.iter().enumerate() {
            f(self, &format!("{field}[{i}]"), *v)?;
        }
        Ok(())
    }
}

impl Scenario {
    /// Refuses non-physical values (radius ≤ 0, dt ≤ 0, NaN, negative σ, …).
    pub fn validate(&self, origin: &str) -> Result<(), ScenarioError> {
        let c = Check { origin };
        self.validate_steps(&c)?;
        self.validate_swarm(&c)?;
        self.validate_control(&c)?;
        self.validate_sensing(&c)?;
        self.validate_comms(&c)?;
        self.validate_estimation(&c)?;
        self.validate_faults(&c)?;
        self.validate_outputs(&c)
    }

    /// The name, the step, the duration and the fix period.
    fn validate_steps(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        if self.name.is_empty() || !self.name.chars().all(|ch| ch.is_ascii_alphanumeric() || "_-.".contains(ch)) {
            return Err(c.fail(
                "name",
                format!("{:?}", self.name),
                "a non-empty name of letters, digits, `_`, `-`, `.`",
            ));
        }
        c.positive("dt", self.dt)?;
        c.positive("duration", self.duration)?;
        if self.duration < self.dt {
            return Err(c.fail("duration", self.duration, "at least one step dt"));
        }
        if self.duration / self.dt > 1.0e8 {
            return Err(c.fail("duration", self.duration, "at most 1e8 steps of dt"));
        }
        if self.fix_every == 0 {
            return Err(c.fail("fix_every", 0, "an integer ≥ 1"));
        }
        Ok(())
    }

    /// The vehicle and the swarm.
    fn validate_swarm(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        let v = &self.vehicle;
        c.positive("vehicle.track_radius_right", v.track_radius_right)?;
        c.positive("vehicle.track_radius_left", v.track_radius_left)?;
        c.positive("vehicle.track_base", v.track_base)?;
        c.non_negative("vehicle.body_radius", v.body_radius)?;

        let s = &self.swarm;
        if self.mrv_count() == 0 {
            return Err(c.fail("swarm.count", s.count, "at least one MRV (swarm.count or swarm.mrvs)"));
        }
        if self.mrv_count() > MAX_MRVS {
            return Err(c.fail("swarm.count", self.mrv_count(), &format!("at most {MAX_MRVS} MRVs")));
        }
        if s.mrvs.iter().all(|m| m.parked) && s.count == 0 {
            return Err(c.fail("swarm.mrvs", "all parked", "at least one MRV that is not parked"));
        }
        c.non_negative("swarm.position_sigma", s.position_sigma)?;
        c.finite("swarm.heading", s.heading)?;
        for (i, m) in s.mrvs.iter().enumerate() {
            c.finite(&format!("swarm.mrvs[{i}].x"), m.x)?;
            c.finite(&format!("swarm.mrvs[{i}].y"), m.y)?;
            c.finite(&format!("swarm.mrvs[{i}].theta"), m.theta)?;
        }
        Ok(())
    }

    /// The control law, the search and the safety filter.
    fn validate_control(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        let k = &self.control;
        c.positive("control.gamma", k.gamma)?;
        c.non_negative("control.k1", k.k1)?;
        c.non_negative("control.k2", k.k2)?;
        c.non_negative("control.k3", k.k3)?;
        c.non_negative("control.k4", k.k4)?;
        c.positive("control.r0", k.r0)?;
        c.non_negative("control.stop_radius", k.stop_radius)?;
        c.positive("control.rhat_min", k.rhat_min)?;
        c.positive("control.search_spacing", k.search_spacing)?;
        c.positive("control.search_lookahead", k.search_lookahead)?;
        if !(k.levy_mu > 1.0 && k.levy_mu <= 3.0) {
            return Err(c.fail("control.levy_mu", k.levy_mu, "a number in (1, 3]"));
        }
        c.positive("control.levy_min_step", k.levy_min_step)?;
        if !(k.levy_max_step.is_finite() && k.levy_max_step >= k.levy_min_step) {
            return Err(c.fail("control.levy_max_step", k.levy_max_step, "a finite number ≥ control.levy_min_step"));
        }
        c.non_negative("control.safety_margin", k.safety_margin)?;
        c.positive("control.safety_lookahead", k.safety_lookahead)?;
        if !(k.safety_rate > 0.0 && k.safety_rate <= 1.0) {
            return Err(c.fail("control.safety_rate", k.safety_rate, "a number in (0, 1]"));
        }
        if k.delay_ticks > MAX_DELAY_TICKS {
            return Err(c.fail("control.delay_ticks", k.delay_ticks, "at most 10000 ticks"));
        }
        c.all("control.prescribed_rates", &k.prescribed_rates, Check::finite)?;
        c.all("control.prescribed_slope", &k.prescribed_slope, Check::finite)?;
        Ok(())
    }

    /// What the MRVs sense, and how late.
    fn validate_sensing(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        let se = &self.sensing;
        c.positive("sensing.target_range", se.target_range)?;
        c.positive("sensing.mrv_range", se.mrv_range)?;
        if se.max_neighbours > MAX_NEIGHBOURS {
            return Err(c.fail("sensing.max_neighbours", se.max_neighbours, &format!("at most {MAX_NEIGHBOURS}")));
        }
        c.non_negative("sensing.range_sigma", se.range_sigma)?;
        c.non_negative("sensing.bearing_sigma", se.bearing_sigma)?;
        if !(0.0..=1.0).contains(&se.beacon_loss) {
            return Err(c.fail("sensing.beacon_loss", se.beacon_loss, "a probability in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&se.neighbour_loss) {
            return Err(c.fail("sensing.neighbour_loss", se.neighbour_loss, "a probability in [0, 1]"));
        }
        if se.delay_ticks.saturating_add(se.delay_jitter_ticks) > MAX_SENSING_AGE_TICKS {
            let (field, value) = if se.delay_ticks > MAX_SENSING_AGE_TICKS {
                ("sensing.delay_ticks", se.delay_ticks)
            } else {
                ("sensing.delay_jitter_ticks", se.delay_jitter_ticks)
            };
            return Err(c.fail(field, value, "delay_ticks + delay_jitter_ticks at most 1000 ticks"));
        }
        Ok(())
    }

    /// The noise models and the estimator.
    fn validate_estimation(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        let n = &self.noise;
        c.all("noise.sigma_omega", &n.sigma_omega, Check::non_negative)?;
        // The filter inverts Λ_vv + H P Hᵀ (Eq. 24): fix noise must be strictly positive.
        c.all("noise.sigma_full", &n.sigma_full, Check::positive)?;
        c.all("noise.sigma_partial", &n.sigma_partial, Check::positive)?;

        let e = &self.estimator;
        c.all("estimator.initial_sigma", &e.initial_sigma, Check::non_negative)?;
        c.all("estimator.p0", &e.p0, Check::positive)?;
        if !(1..=64).contains(&e.hypotheses) {
            return Err(c.fail("estimator.hypotheses", e.hypotheses, "an integer from 1 to 64"));
        }
        c.positive("estimator.split_bearing", e.split_bearing)?;
        if !(0.0..0.5).contains(&e.prune_weight) {
            return Err(c.fail("estimator.prune_weight", e.prune_weight, "a number in [0, 0.5)"));
        }
        c.non_negative("estimator.merge_distance", e.merge_distance)?;
        c.non_negative("estimator.reseed_nis", e.reseed_nis)?;
        Ok(())
    }

    /// Messages between neighbours, and what needs them.
    fn validate_comms(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        let m = &self.comms;
        if m.message_bytes as usize > MAX_MESSAGE_BYTES {
            return Err(c.fail("comms.message_bytes", m.message_bytes, "at most 64 bytes (0: messages off)"));
        }
        if let Some(r) = m.range
            && !(r.is_finite() && r > 0.0 && r <= self.sensing.mrv_range)
        {
            return Err(c.fail(
                "comms.range",
                r,
                &format!(
                    "a range in (0, sensing.mrv_range = {}] m (a message rides on the receiver's neighbour entry)",
                    self.sensing.mrv_range
                ),
            ));
        }
        if !(0.0..=1.0).contains(&m.loss) {
            return Err(c.fail("comms.loss", m.loss, "a probability in [0, 1]"));
        }
        if m.delay_ticks > MAX_SENSING_AGE_TICKS {
            return Err(c.fail("comms.delay_ticks", m.delay_ticks, "at most 1000 ticks"));
        }
        if self.control.cooperation == Cooperation::Relay && m.message_bytes == 0 {
            return Err(c.fail(
                "control.cooperation",
                "\"relay\"",
                "comms.message_bytes ≥ 1 with relay (its hop counts are messages), or true/false",
            ));
        }
        if self.faults.byzantine_count > 0 && self.faults.byzantine_lie.in_messages() && m.message_bytes == 0 {
            return Err(c.fail(
                "faults.byzantine_lie",
                self.faults.byzantine_lie.name(),
                "always_on or blind_on without messages (garbage and replay lie in messages: set comms.message_bytes ≥ 1)",
            ));
        }
        Ok(())
    }

    /// Arrival and the faults.
    fn validate_faults(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        c.positive("arrival.radius", self.arrival.radius)?;
        let f = &self.faults;
        if f.late_warn_ticks == 0 {
            return Err(c.fail("faults.late_warn_ticks", 0, "a whole number of ticks ≥ 1"));
        }
        if !(0.0..=1.0).contains(&f.crash_fraction) {
            return Err(c.fail("faults.crash_fraction", f.crash_fraction, "a fraction in [0, 1]"));
        }
        if !(0.0..=1.0).contains(&f.hang_fraction) {
            return Err(c.fail("faults.hang_fraction", f.hang_fraction, "a fraction in [0, 1]"));
        }
        if f.crash_fraction + f.hang_fraction > 1.0 + 1e-12 {
            return Err(c.fail(
                "faults.hang_fraction",
                f.hang_fraction,
                "at most 1 − faults.crash_fraction (a hung agent is not also crashed)",
            ));
        }
        if !(f.restart_join_s.is_finite() && f.restart_join_s > 0.0 && f.restart_join_s <= 3600.0) {
            return Err(c.fail("faults.restart_join_s", f.restart_join_s, "seconds in (0, 3600]"));
        }
        let [shortest, longest] = f.hang_seconds;
        if !(shortest.is_finite() && longest.is_finite() && shortest > 0.0 && shortest <= longest) {
            return Err(c.fail(
                "faults.hang_seconds",
                format!("[{shortest}, {longest}]"),
                "[shortest, longest] seconds with 0 < shortest ≤ longest",
            ));
        }
        let agents = self.swarm.count + self.swarm.mrvs.iter().filter(|m| !m.parked).count();
        if f.byzantine_count as usize > agents {
            return Err(c.fail("faults.byzantine_count", f.byzantine_count, &format!("at most the {agents} agents")));
        }
        Ok(())
    }

    /// The outputs and the variants.
    fn validate_outputs(&self, c: &Check<'_>) -> Result<(), ScenarioError> {
        if self.output.every == 0 {
            return Err(c.fail("output.every", 0, "an integer ≥ 1"));
        }
        for f in &self.output.figures {
            if !FIGURE_NAMES.contains(&f.as_str()) {
                return Err(c.fail("output.figures", format!("{f:?}"), &format!("one of {}", FIGURE_NAMES.join(", "))));
            }
        }
        let mut names = std::collections::BTreeSet::new();
        for v in &self.variants {
            if v.name.is_empty() || !v.name.chars().all(|ch| ch.is_ascii_alphanumeric() || "_-".contains(ch)) {
                return Err(c.fail("variants.name", format!("{:?}", v.name), "letters, digits, `_` or `-`"));
            }
            if !names.insert(v.name.as_str()) {
                return Err(c.fail("variants.name", &v.name, "names that are unique"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::scenario::{parse, parse_set_flag};

    fn refused(flag: &str, field: &str) {
        let ov = parse_set_flag(flag).expect("flag");
        let e = parse("", "t.toml", &[ov]).expect_err(flag);
        assert!(e.to_string().contains(field), "{flag}: {e}");
    }

    #[test]
    fn non_physical_values_are_refused_by_field() {
        refused("dt=0", "dt");
        refused("dt=-0.1", "dt");
        refused("dt=nan", "dt");
        refused("vehicle.track_radius_left=0", "vehicle.track_radius_left");
        refused("noise.sigma_omega=[0.1, -1.0]", "noise.sigma_omega[1]");
        refused("noise.sigma_full=[0.1, 0.1, 0.0]", "noise.sigma_full[2]");
        refused("sensing.beacon_loss=1.5", "sensing.beacon_loss");
        refused("control.delay_ticks=10001", "control.delay_ticks");
        refused("sensing.neighbour_loss=-0.1", "sensing.neighbour_loss");
        refused("sensing.delay_ticks=1001", "sensing.delay_ticks");
        refused("faults.crash_fraction=1.5", "faults.crash_fraction");
        refused("faults.hang_fraction=-0.5", "faults.hang_fraction");
        refused("faults.hang_seconds=[5.0, 1.0]", "faults.hang_seconds");
        refused("faults.restart_join_s=0", "faults.restart_join_s");
        refused("faults.byzantine_count=41", "faults.byzantine_count");
        refused("faults.byzantine_lie=\"sometimes\"", "faults.byzantine_lie");
        refused("sensing.delay_jitter_ticks=1001", "sensing.delay_jitter_ticks");
        refused("comms.message_bytes=65", "comms.message_bytes");
        refused("comms.range=76", "comms.range");
        refused("comms.range=0", "comms.range");
        refused("comms.loss=1.5", "comms.loss");
        refused("comms.delay_ticks=1001", "comms.delay_ticks");
        refused("control.cooperation=\"relay\"", "control.cooperation");
        refused("control.cooperation=\"always\"", "control.cooperation");
        refused("sensing.max_neighbours=65", "sensing.max_neighbours");
        refused("fix_every=0", "fix_every");
        refused("estimator.p0=[1.0, 0.0, 1.0]", "estimator.p0[1]");
        refused("sensing.mrv_range=inf", "sensing.mrv_range");
        refused("estimator.kind=pf", "estimator.kind");
        refused("estimator.hypotheses=0", "estimator.hypotheses");
        refused("estimator.hypotheses=65", "estimator.hypotheses");
        refused("estimator.split_bearing=0", "estimator.split_bearing");
        refused("estimator.prune_weight=0.5", "estimator.prune_weight");
        refused("estimator.merge_distance=-1", "estimator.merge_distance");
    }

    #[test]
    fn messages_and_what_needs_them_are_checked_together() {
        let with = |flags: &[&str]| {
            let ov: Vec<_> = flags.iter().map(|f| parse_set_flag(f).expect("flag")).collect();
            parse("", "t.toml", &ov)
        };
        let e = with(&["faults.byzantine_count=2", "faults.byzantine_lie=\"garbage\""]).expect_err("no messages");
        assert!(e.to_string().contains("faults.byzantine_lie"), "{e}");
        with(&["faults.byzantine_count=2", "faults.byzantine_lie=\"replay\"", "comms.message_bytes=8"])
            .expect("messages on");
        let s = with(&["control.cooperation=\"relay\"", "comms.message_bytes=1", "comms.range=40"]).expect("relay");
        assert_eq!((s.control.cooperation, s.comms_range()), (crate::scenario::Cooperation::Relay, 40.0));
        let e =
            with(&["comms.message_bytes=8", "sensing.mrv_range=30", "comms.range=40"]).expect_err("beyond the sensor");
        assert!(e.to_string().contains("comms.range") && e.to_string().contains("30"), "{e}");
        // The report's `true` and `false` still mean the beacon and none, and are written back so.
        for (flag, name) in [("true", "beacon"), ("false", "none"), ("\"beacon\"", "beacon"), ("\"none\"", "none")] {
            let s = with(&[&format!("control.cooperation={flag}")]).expect(flag);
            assert_eq!(s.control.cooperation.name(), name);
            let again = parse(&crate::scenario::to_toml(&s).expect("toml"), "t.toml", &[]).expect("round trip");
            assert_eq!(again.control.cooperation, s.control.cooperation);
        }
        assert_eq!(with(&[]).expect("default").comms_range(), 75.0);
    }

    #[test]
    fn defaults_are_valid() {
        parse("", "t.toml", &[]).expect("defaults are the report's Fig. 10 run");
    }
}
