//! The link fault options shared by the subcommands that simulate a faulty radio link:
//! [`LinkFaultArgs`] in `crossway vehicles` and `crossway demo` (passed on to the vehicles),
//! and with the age rule ([`FaultArgs`]) in `crossway eval`'s offline twin.

use crossway::control::link::{
    AgeRule, LinkFaultConfig, GONE_AFTER_CYCLES, MAX_CARRY_CYCLES, SERVE_MAX_AGE_CYCLES,
};
use crossway::eval::FaultyLink;

/// `--drop P --delay-ms MEAN[,JITTER] --unsynchronised`: lost, late and unsynchronised
/// vehicle states (docs/faults.md), deterministic per seed.
#[derive(Debug, Clone, Default, clap::Args)]
pub struct LinkFaultArgs {
    /// Probability that a vehicle's state message of a cycle is lost (0 to 1).
    #[arg(long = "drop", value_name = "P")]
    pub drop_probability: Option<f64>,
    /// Delivery delay of state messages: a mean and an optional jitter in ms, uniform in
    /// [MEAN - JITTER, MEAN + JITTER] (the jitter may not exceed the mean), e.g. `20,10`.
    #[arg(long, value_name = "MEAN[,JITTER]", value_parser = parse_delay_ms)]
    pub delay_ms: Option<(f64, f64)>,
    /// Each vehicle publishes at its own random phase within the 0.1 s cycle, fixed for its
    /// life (deterministic per seed), instead of all at the cycle's start.
    #[arg(long)]
    pub unsynchronised: bool,
}

impl LinkFaultArgs {
    /// The faults asked for, `None` when no option was given (the perfect link).
    pub fn config(&self) -> anyhow::Result<Option<LinkFaultConfig>> {
        if self.drop_probability.is_none() && self.delay_ms.is_none() && !self.unsynchronised {
            return Ok(None);
        }
        let (delay_mean_ms, delay_jitter_ms) = self.delay_ms.unwrap_or((0.0, 0.0));
        let config = LinkFaultConfig {
            drop_probability: self.drop_probability.unwrap_or(0.0),
            delay_mean_ms,
            delay_jitter_ms,
            unsynchronised: self.unsynchronised,
        };
        config.validate()?;
        Ok(Some(config))
    }

    /// The same options on a command line (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        let mut out = Vec::new();
        if let Some(p) = self.drop_probability {
            out.extend(["--drop".to_string(), p.to_string()]);
        }
        if let Some((mean, jitter)) = self.delay_ms {
            out.extend(["--delay-ms".to_string(), format!("{mean},{jitter}")]);
        }
        if self.unsynchronised {
            out.push("--unsynchronised".to_string());
        }
        out
    }
}

/// The link faults and the age rule of `crossway eval`'s offline twin.
#[derive(Debug, Clone, clap::Args)]
pub struct FaultArgs {
    /// The faults.
    #[command(flatten)]
    pub link: LinkFaultArgs,
    /// Oldest state (cycles of 0.1 s) on which a vehicle is still served as usual, carried
    /// forward with its commands; older states brake it.
    #[arg(long, value_name = "CYCLES", default_value_t = SERVE_MAX_AGE_CYCLES)]
    pub serve_max_age: u32,
    /// Oldest state (cycles) that keeps a vehicle in the scene; older, it counts as gone.
    #[arg(long, value_name = "CYCLES", default_value_t = GONE_AFTER_CYCLES)]
    pub gone_after: u32,
}

impl Default for FaultArgs {
    /// No fault, the default age rule (as the command line's defaults).
    fn default() -> Self {
        Self {
            link: LinkFaultArgs::default(),
            serve_max_age: SERVE_MAX_AGE_CYCLES,
            gone_after: GONE_AFTER_CYCLES,
        }
    }
}

impl FaultArgs {
    /// The age rule asked for (checked: serving may not outlast the scene).
    pub fn rule(&self) -> anyhow::Result<AgeRule> {
        if self.serve_max_age > self.gone_after || self.gone_after > MAX_CARRY_CYCLES {
            anyhow::bail!(
                "need --serve-max-age <= --gone-after <= {MAX_CARRY_CYCLES}, got {} and {}",
                self.serve_max_age,
                self.gone_after
            );
        }
        Ok(AgeRule {
            serve_max_age_cycles: self.serve_max_age,
            gone_after_cycles: self.gone_after,
        })
    }

    /// The offline twin's link of these options (`None`: no fault option, the perfect link).
    pub fn link(&self) -> anyhow::Result<Option<FaultyLink>> {
        Ok(match self.config()? {
            Some(c) => Some(FaultyLink::new(c, self.rule()?)?),
            None => None,
        })
    }

    /// The faults asked for, `None` when no option was given (the perfect link).
    pub fn config(&self) -> anyhow::Result<Option<LinkFaultConfig>> {
        self.link.config()
    }
}

/// One line saying which faults and age rule apply, for the heading of a report.
pub fn describe(link: &FaultyLink) -> String {
    let c = link.config();
    let r = link.rule();
    let phases = if c.unsynchronised {
        "unsynchronised phases"
    } else {
        "synchronised"
    };
    let braked = if r.serve_max_age_cycles < r.gone_after_cycles {
        format!(", braked up to {}", r.gone_after_cycles)
    } else {
        String::new()
    };
    format!(
        "link: {}% of states lost, delay {} +- {} ms, {phases}; states served up to {} cycles old{braked}, then the vehicle is gone",
        c.drop_probability * 100.0,
        c.delay_mean_ms,
        c.delay_jitter_ms,
        r.serve_max_age_cycles,
    )
}

/// Parses `MEAN` or `MEAN,JITTER` (ms).
fn parse_delay_ms(text: &str) -> Result<(f64, f64), String> {
    let number = |t: &str| {
        t.trim()
            .parse::<f64>()
            .map_err(|e| format!("`{t}` is not a number of ms: {e}"))
    };
    match text.split_once(',') {
        None => Ok((number(text)?, 0.0)),
        Some((mean, jitter)) => Ok((number(mean)?, number(jitter)?)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_parses_with_and_without_jitter() {
        assert_eq!(parse_delay_ms("20"), Ok((20.0, 0.0)));
        assert_eq!(parse_delay_ms("20,10"), Ok((20.0, 10.0)));
        assert!(parse_delay_ms("20,x").is_err());
        assert!(parse_delay_ms("").is_err());
    }

    #[test]
    fn no_option_means_no_faults_and_bad_ones_are_refused() {
        assert!(FaultArgs::default().config().unwrap().is_none());
        let only_phase = FaultArgs {
            link: LinkFaultArgs {
                unsynchronised: true,
                ..LinkFaultArgs::default()
            },
            ..FaultArgs::default()
        };
        let c = only_phase.config().unwrap().unwrap();
        assert_eq!(c.drop_probability, 0.0);
        assert!(c.unsynchronised);
        let bad = FaultArgs {
            link: LinkFaultArgs {
                drop_probability: Some(0.2),
                delay_ms: Some((5.0, 10.0)),
                unsynchronised: false,
            },
            ..FaultArgs::default()
        };
        assert!(bad.config().is_err());
    }

    #[test]
    fn options_pass_through_to_a_child_unchanged() {
        let args = LinkFaultArgs {
            drop_probability: Some(0.2),
            delay_ms: Some((20.0, 10.0)),
            unsynchronised: true,
        };
        assert_eq!(
            args.to_args(),
            ["--drop", "0.2", "--delay-ms", "20,10", "--unsynchronised"]
        );
        assert_eq!(parse_delay_ms(&args.to_args()[3]), Ok((20.0, 10.0)));
        assert!(LinkFaultArgs::default().to_args().is_empty());
    }
}
