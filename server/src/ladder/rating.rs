//! Team ratings: Weng-Lin (the Bayesian approximation behind OpenSkill), computed by the
//! `skillratings` crate. A rating is a mean `mu` and an uncertainty `sigma`; the
//! leaderboard orders by the conservative score `mu - 3 sigma`.

use skillratings::weng_lin::{weng_lin_two_teams, WengLinConfig, WengLinRating};
use skillratings::Outcomes;

/// One entrant's rating.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rating {
    pub mu: f64,
    pub sigma: f64,
}

impl Default for Rating {
    /// A new entrant: the crate's defaults, mu 25, sigma 25/3.
    fn default() -> Rating {
        let r = WengLinRating::new();
        Rating {
            mu: r.rating,
            sigma: r.uncertainty,
        }
    }
}

impl Rating {
    /// The conservative score `mu - 3 sigma`: a rating the entrant very likely has at least.
    pub fn score(&self) -> f64 {
        self.mu - 3.0 * self.sigma
    }

    fn weng_lin(self) -> WengLinRating {
        WengLinRating {
            rating: self.mu,
            uncertainty: self.sigma,
        }
    }

    fn of(r: WengLinRating) -> Rating {
        Rating {
            mu: r.rating,
            sigma: r.uncertainty,
        }
    }
}

/// How a two-team match ended, from side 0's view.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SideResult {
    Side0,
    Side1,
    Tie,
}

impl SideResult {
    /// The score of `side` (0 or 1): 1 for a win, 0.5 for a tie, 0 for a loss.
    pub fn score(self, side: usize) -> f64 {
        match (self, side) {
            (SideResult::Tie, _) => 0.5,
            (SideResult::Side0, 0) | (SideResult::Side1, 1) => 1.0,
            _ => 0.0,
        }
    }
}

/// The new ratings of the members of two teams after a match. An entrant that plays both
/// seats of its team is a team of one (its two seats are one policy, rated once).
pub fn update(
    side0: &[Rating],
    side1: &[Rating],
    result: SideResult,
) -> (Vec<Rating>, Vec<Rating>) {
    let a: Vec<WengLinRating> = side0.iter().map(|r| r.weng_lin()).collect();
    let b: Vec<WengLinRating> = side1.iter().map(|r| r.weng_lin()).collect();
    let outcome = match result {
        SideResult::Side0 => Outcomes::WIN,
        SideResult::Side1 => Outcomes::LOSS,
        SideResult::Tie => Outcomes::DRAW,
    };
    let (a, b) = weng_lin_two_teams(&a, &b, &outcome, &WengLinConfig::new());
    (
        a.into_iter().map(Rating::of).collect(),
        b.into_iter().map(Rating::of).collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn winners_rise_losers_fall_ties_pull_together_and_uncertainty_shrinks() {
        let (a, b) = (Rating::default(), Rating::default());
        let (w, l) = update(&[a], &[b], SideResult::Side0);
        assert!(w[0].mu > a.mu && l[0].mu < b.mu, "{w:?} {l:?}");
        assert!(w[0].sigma < a.sigma && l[0].sigma < b.sigma);
        let (l2, w2) = update(&[a], &[b], SideResult::Side1);
        assert!((w2[0].mu - w[0].mu).abs() < 1e-9 && (l2[0].mu - l[0].mu).abs() < 1e-9);
        let strong = Rating {
            mu: 35.0,
            sigma: 3.0,
        };
        let (s, weak) = update(&[strong], &[a], SideResult::Tie);
        assert!(s[0].mu < strong.mu && weak[0].mu > a.mu);
        assert_eq!(SideResult::Tie.score(1), 0.5);
        assert_eq!(SideResult::Side1.score(1), 1.0);
        assert_eq!(SideResult::Side1.score(0), 0.0);
        assert!((Rating::default().score() - 0.0).abs() < 1e-9);
    }
}
