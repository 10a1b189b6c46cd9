//! Game settings: the reference's configs (`pommerman/configs.py`) and the per-seat starting
//! stats the paper's ablations vary.

use std::fmt;
use std::str::FromStr;

/// The largest board side the engine holds. The reference's configs use 11 at most, but it
/// loads and plays a state of any size; we hold up to 14, the most that SimpleAgent's search
/// grid takes (rows of 16 cells with a border all round, cell indices in a byte). Larger
/// states are refused when read. The fixed-size arrays of states and observations are sized
/// by it: raising it from 11 to 14 left step and observation times as they were but doubled
/// the time of a by-value `State::clone` (a bigger value to move; `clone_from` copies only
/// what is in use and got faster; README "Speed").
pub const MAX_BOARD_SIZE: usize = 14;
/// Cells of the largest board.
pub const MAX_CELLS: usize = MAX_BOARD_SIZE * MAX_BOARD_SIZE;
/// The largest board side that [`Config`] generates boards for (the reference's largest
/// configured board; the generator's flood fill holds a board in 128 bits).
pub const MAX_GENERATED_BOARD_SIZE: usize = 11;
/// The reference's `AGENT_VIEW_SIZE`: how far agents see in the partially observable games.
pub const AGENT_VIEW_SIZE: u8 = 4;
/// Seats of the largest game.
pub const MAX_AGENTS: usize = 4;
/// The env module path every v0 game reports as `game_env`.
pub const GAME_ENV_V0: &str = "pommerman.envs.v0:Pomme";
/// The radio game's module path (its observations' `game_env`).
pub const GAME_ENV_V2: &str = "pommerman.envs.v2:Pomme";
/// Steps a bomb waits before it explodes (`DEFAULT_BOMB_LIFE`).
pub const DEFAULT_BOMB_LIFE: u8 = 9;
/// Blast strength of a new agent (`DEFAULT_BLAST_STRENGTH`).
pub const DEFAULT_BLAST_STRENGTH: u8 = 2;
/// The most ammo an agent can hold (`Bomber.incr_ammo`).
pub const MAX_AMMO: u8 = 10;

/// The reference's `GameType`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum GameType {
    /// Four agents, each for itself.
    Ffa = 1,
    /// Two teams of two: seats 0 and 2 against 1 and 3.
    Team = 2,
    /// The Team game with a radio: each action may carry a message of [`RADIO_NUM_WORDS`]
    /// words that the teammate sees in its next observation.
    TeamRadio = 3,
    /// Two agents on the small board.
    OneVsOne = 4,
}

impl GameType {
    /// The game type with the reference's id.
    pub fn from_id(id: u8) -> Option<GameType> {
        match id {
            1 => Some(GameType::Ffa),
            2 => Some(GameType::Team),
            3 => Some(GameType::TeamRadio),
            4 => Some(GameType::OneVsOne),
            _ => None,
        }
    }

    /// The reference's id.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// Seats in a game of this type.
    pub fn num_agents(self) -> usize {
        match self {
            GameType::OneVsOne => 2,
            GameType::Ffa | GameType::Team | GameType::TeamRadio => 4,
        }
    }

    /// Whether seats play in two teams (Team and TeamRadio: the same rules).
    pub fn is_team(self) -> bool {
        matches!(self, GameType::Team | GameType::TeamRadio)
    }

    /// Whether actions carry radio messages.
    pub fn has_radio(self) -> bool {
        self == GameType::TeamRadio
    }
}

/// What the forward model and the observation builder need to know about a game; travels
/// with every [`State`](crate::State) so that stepping needs nothing else.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Rules {
    pub game_type: GameType,
    /// The game ends (as a tie unless a side has won) when the step count reaches this.
    pub max_steps: u32,
    /// Observations fog cells farther than `view_size` from the agent.
    pub partially_observable: bool,
    /// Half-width of the square an agent sees, when partially observable.
    pub view_size: u8,
    /// Cap on blast strength from range power-ups: the reference uses the view size, or 10
    /// when the env has none (`Pomme.step`); [`Rules::blast_cap`] derives it so.
    pub max_blast_strength: u8,
}

impl Rules {
    /// The reference's cap on blast strength in an env of view size `view_size` (0 for an
    /// env without one): `max_blast_strength = self._agent_view_size or 10` in `Pomme.step`,
    /// whether or not the env is partially observable.
    pub const fn blast_cap(view_size: u8) -> u8 {
        if view_size == 0 {
            10
        } else {
            view_size
        }
    }
}

/// An agent's stats at the start of a game.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct StartStats {
    pub ammo: u8,
    pub blast_strength: u8,
    pub can_kick: bool,
}

impl Default for StartStats {
    fn default() -> Self {
        StartStats {
            ammo: 1,
            blast_strength: DEFAULT_BLAST_STRENGTH,
            can_kick: false,
        }
    }
}

/// Everything that defines a kind of game: rules plus how boards are generated.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Config {
    /// The reference env id this config reproduces, e.g. `PommeTeamCompetition-v0`.
    pub env_id: String,
    pub rules: Rules,
    pub board_size: u8,
    pub num_rigid: u16,
    pub num_wood: u16,
    pub num_items: u16,
    /// Starting stats per seat (the paper's ablations change the learning team's).
    pub start: [StartStats; MAX_AGENTS],
}

impl Config {
    /// `PommeTeamCompetition-v0`: 2v2 on 11x11, partially observable with view 4.
    pub fn team() -> Config {
        Config {
            env_id: "PommeTeamCompetition-v0".into(),
            rules: Rules {
                game_type: GameType::Team,
                max_steps: 800,
                partially_observable: true,
                view_size: AGENT_VIEW_SIZE,
                max_blast_strength: Rules::blast_cap(AGENT_VIEW_SIZE),
            },
            board_size: 11,
            num_rigid: 36,
            num_wood: 36,
            num_items: 20,
            start: [StartStats::default(); MAX_AGENTS],
        }
    }

    /// `PommeFFACompetition-v0`: four agents on 11x11, fully observable.
    pub fn ffa() -> Config {
        Config {
            env_id: "PommeFFACompetition-v0".into(),
            rules: Rules {
                game_type: GameType::Ffa,
                max_steps: 800,
                partially_observable: false,
                view_size: 0,
                max_blast_strength: Rules::blast_cap(0),
            },
            ..Config::team()
        }
    }

    /// `PommeRadioCompetition-v2`: the Team game with a radio (each action may carry two
    /// words from a vocabulary of 8 for the teammate).
    pub fn radio() -> Config {
        let team = Config::team();
        Config {
            env_id: "PommeRadioCompetition-v2".into(),
            rules: Rules {
                game_type: GameType::TeamRadio,
                ..team.rules
            },
            ..team
        }
    }

    /// `OneVsOne-v0`: two agents on 8x8, fully observable.
    pub fn one_vs_one() -> Config {
        Config {
            env_id: "OneVsOne-v0".into(),
            rules: Rules {
                game_type: GameType::OneVsOne,
                max_steps: 800,
                partially_observable: false,
                view_size: 0,
                max_blast_strength: Rules::blast_cap(0),
            },
            board_size: 8,
            num_rigid: 16,
            num_wood: 16,
            num_items: 10,
            start: [StartStats::default(); MAX_AGENTS],
        }
    }

    /// The config of a reference env id (one of [`ENV_IDS`]) or of a short name (`team`,
    /// `ffa`, `1v1`). The `Fast` variants differ from theirs only in the reference's
    /// rendering speed; `PommeTeam-v0` is the Team game fully observable.
    pub fn by_name(name: &str) -> Result<Config, UnknownEnv> {
        let config = match name {
            "team" | "PommeTeamCompetition-v0" | "PommeTeamCompetitionFast-v0" => Config::team(),
            "PommeTeam-v0" | "PommeTeamFast-v0" => Config {
                rules: Rules {
                    partially_observable: false,
                    view_size: 0,
                    max_blast_strength: Rules::blast_cap(0),
                    ..Config::team().rules
                },
                ..Config::team()
            },
            "ffa" | "PommeFFACompetition-v0" | "PommeFFACompetitionFast-v0" | "PommeFFAFast-v0" => {
                Config::ffa()
            }
            "1v1" | "one_vs_one" | "OneVsOne-v0" => Config::one_vs_one(),
            "radio" | "PommeRadioCompetition-v2" | "PommeRadio-v2" => Config::radio(),
            _ => return Err(UnknownEnv(name.to_string())),
        };
        let env_id = if ENV_IDS.contains(&name) {
            name.to_string()
        } else {
            config.env_id
        };
        Ok(Config { env_id, ..config })
    }

    /// Seats in this game.
    pub fn num_agents(&self) -> usize {
        self.rules.game_type.num_agents()
    }

    /// Checks that boards of this config can be generated and held.
    pub fn validate(&self) -> Result<(), String> {
        let size = self.board_size as usize;
        if !(5..=MAX_GENERATED_BOARD_SIZE).contains(&size) {
            return Err(format!(
                "board_size {size} is outside 5..={MAX_GENERATED_BOARD_SIZE}, the boards generated"
            ));
        }
        if !self.num_rigid.is_multiple_of(2) || !self.num_wood.is_multiple_of(2) {
            return Err(
                "num_rigid and num_wood must be even (walls are laid in mirrored pairs)".into(),
            );
        }
        let off_diagonal = size * size - size;
        if (self.num_rigid + self.num_wood) as usize + 16 > off_diagonal {
            return Err(format!(
                "{} rigid and {} wood walls do not fit a {size}x{size} board",
                self.num_rigid, self.num_wood
            ));
        }
        if self.num_items > self.num_wood {
            return Err(format!(
                "{} items cannot hide under {} wood walls",
                self.num_items, self.num_wood
            ));
        }
        for (seat, s) in self.start.iter().enumerate() {
            if s.blast_strength == 0 {
                return Err(format!("seat {seat}: blast_strength must be at least 1"));
            }
        }
        Ok(())
    }
}

/// The reference's env ids that [`Config::by_name`] plays (its v0 games and the radio
/// game; the collapsing-board v1 games are not here).
pub const ENV_IDS: [&str; 10] = [
    "PommeTeamCompetition-v0",
    "PommeTeamCompetitionFast-v0",
    "PommeTeam-v0",
    "PommeTeamFast-v0",
    "PommeFFACompetition-v0",
    "PommeFFACompetitionFast-v0",
    "PommeFFAFast-v0",
    "OneVsOne-v0",
    "PommeRadioCompetition-v2",
    "PommeRadio-v2",
];

/// Words in a radio message (the reference's `RADIO_NUM_WORDS`).
pub const RADIO_NUM_WORDS: usize = 2;
/// Words a radio message draws from (the reference's `RADIO_VOCAB_SIZE`).
pub const RADIO_VOCAB_SIZE: u8 = 8;

/// An env name that no config matches.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownEnv(pub String);

impl fmt::Display for UnknownEnv {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown env '{}': known are team, ffa, 1v1, radio, {}",
            self.0,
            ENV_IDS.join(", ")
        )
    }
}

impl std::error::Error for UnknownEnv {}

impl FromStr for Config {
    type Err = UnknownEnv;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Config::by_name(s)
    }
}
