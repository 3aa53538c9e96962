//! The plant's end of an instance, for every process that takes the plant's place: the
//! simulator (`tactus-sim`) and the bridge to a real robot (`tactus-fri`). It writes the
//! [`PlantState`] board and signals the state event; it reads tactusd's [`JointCommand`]
//! board (tactusd creates it) and waits on the command event. Set-up ([`PlantEnd::open`])
//! may allocate and fail; [`publish`](PlantEnd::publish), [`wait_until`](PlantEnd::wait_until)
//! and [`command`](PlantEnd::command) do neither. Looking for the command board
//! ([`look_for_command_board`](PlantEnd::look_for_command_board)) may allocate: it runs
//! only while there is none, every 100 ms.

use crate::{BusError, ENTRY};
use std::time::Duration;
use tactus_core::wire::messages::{JointCommand, PlantState, ServiceNames};

/// Why the plant lets go of the daemon's command board ([`PlantEnd::release_command_board`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BoardRelease {
    /// The daemon fell silent (it may have died).
    Silent,
    /// The board brought no new command since it was opened.
    Unused,
}

/// The daemon's command board with our reader and its entry.
type CommandPort = (
    crate::Board,
    iceoryx2::port::reader::Reader<crate::Ipc, u64>,
    iceoryx2::port::reader::EntryHandle<crate::Ipc, u64, JointCommand>,
);

/// The plant's ports on one instance. See the module docs.
pub struct PlantEnd {
    _node: iceoryx2::node::Node<crate::Ipc>,
    /// Opens the daemon's command board: iceoryx2 waits up to its creation timeout on a
    /// service in creation, 1 s by default, which stalled the plant's clock for a second
    /// when a daemon died while creating its board (`tests/waits.rs`, 50 kills). With 1 ms
    /// one look costs at most iceoryx2's 25 ms wait tick, and only in that case.
    board_node: iceoryx2::node::Node<crate::Ipc>,
    listener: iceoryx2::port::listener::Listener<crate::Ipc>,
    notifier: iceoryx2::port::notifier::Notifier<crate::Ipc>,
    state_board: crate::WrittenBoard<PlantState>,
    _events: (crate::Event, crate::Event),
    command_board_name: String,
    command_port: Option<CommandPort>,
    next_board_look_ns: u64,
}

impl std::fmt::Debug for PlantEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlantEnd").field("command_board", &self.command_port.is_some()).finish_non_exhaustive()
    }
}

impl PlantEnd {
    /// Opens the plant's ports on the instance of `names` as program `program` (a node
    /// name's prefix: `tactus-sim`, `tactus-fri`). A second plant on the instance is
    /// refused (the state board has one writer); after a crash of ours, the daemon releases
    /// our old board once we have been silent for its `plant_silent_ms`, and this waits
    /// up to 10 s for that.
    pub fn open(program: &str, instance: &str, names: &ServiceNames) -> Result<PlantEnd, BusError> {
        let node = crate::node(&format!("{program}-{instance}"))?;
        let board_node =
            crate::node_with_creation_timeout(&format!("{program}-{instance}-boards"), Duration::from_millis(1))?;
        // Ports before the board: the daemon waits for the board, so when it connects, our
        // listener and notifier already exist and its first notification needs no new
        // connection (which would allocate on its real-time thread).
        let command_event = crate::event(&node, &names.command_event)?;
        let listener = command_event.listener_builder().create().map_err(crate::port_error("command listener"))?;
        let state_event = crate::event(&node, &names.state_event)?;
        let notifier = state_event.notifier_builder().create().map_err(crate::port_error("state notifier"))?;
        let state_board = crate::take_board(
            &node,
            &names.state_board,
            PlantState::empty(),
            Duration::from_secs(10),
            &crate::termination_requested,
        )?;
        Ok(PlantEnd {
            _node: node,
            board_node,
            listener,
            notifier,
            state_board,
            _events: (command_event, state_event),
            command_board_name: names.command_board.clone(),
            command_port: None,
            next_board_look_ns: 0,
        })
    }

    /// Writes `state` on the board and signals it.
    pub fn publish(&mut self, state: PlantState) {
        self.state_board.entry.update_with_copy(state);
        let _ = self.notifier.notify();
    }

    /// Signals the state event again without a new state (lockstep's reminder to a daemon
    /// that started after the first signal).
    pub fn notify_again(&self) {
        let _ = self.notifier.notify();
    }

    /// While there is no command board, looks for it (tactusd creates it) once every
    /// 100 ms of `now_ns`; true when it looked. May allocate, only when it looks.
    pub fn look_for_command_board(&mut self, now_ns: u64) -> bool {
        if self.command_port.is_some() || now_ns < self.next_board_look_ns {
            return false;
        }
        self.next_board_look_ns = now_ns + 100_000_000;
        self.command_port = open_command_board(&self.board_node, &self.command_board_name);
        true
    }

    /// True while we read a command board.
    pub fn has_command_board(&self) -> bool {
        self.command_port.is_some()
    }

    /// The newest command on the daemon's board (None: no board yet).
    pub fn command(&self) -> Option<JointCommand> {
        self.command_port.as_ref().map(|(_, _, entry)| *entry.get())
    }

    /// Waits for the daemon's signal until `deadline_ns` (`CLOCK_MONOTONIC`) at most.
    pub fn wait_until(&self, deadline_ns: u64) -> crate::Wake {
        crate::wait_until(&self.listener, deadline_ns)
    }

    /// Drops our reader of the daemon's command board after the daemon fell silent. If it
    /// died, its board (whose entry a dead writer keeps marked taken, iceoryx2 0.10) must
    /// go away before a restarted daemon can create a fresh one: dropping the last live
    /// owner removes it, and the restarted daemon clears the dead one when it starts. We
    /// look for the board again every 100 ms, so a daemon that only stalled is back within
    /// that.
    ///
    /// The plant never cleans dead nodes itself: iceoryx2's clean-up of a dead node opens
    /// its services, makes a node and waits on services still in creation with the dead
    /// node's own creation timeout (1 s each), seconds the plant's clock must not wait
    /// (found: a plant that stopped publishing right after its daemon was killed,
    /// `tests/waits.rs`).
    ///
    /// `why` [`BoardRelease::Unused`]: a board that brought no new command since we opened it
    /// (its writer died before its first command, or a dead daemon's old board the next
    /// daemon has not cleared yet) goes the same way, quietly: with no daemon started, a dead
    /// board is reopened and dropped again every look.
    pub fn release_command_board(&mut self, seq: u64, why: BoardRelease) {
        if self.command_port.take().is_some() {
            match why {
                BoardRelease::Silent => tracing::info!(seq, "released the silent daemon's command board"),
                BoardRelease::Unused => tracing::debug!(seq, "dropped a command board that brought no command"),
            }
        }
    }
}

/// One attempt at the daemon's command board (it creates the board). May allocate.
fn open_command_board(node: &iceoryx2::node::Node<crate::Ipc>, name: &str) -> Option<CommandPort> {
    let board = crate::open_board_retrying(node, name, Duration::ZERO, &|| true).ok()?;
    let reader = board.reader_builder().create().ok()?;
    let entry = reader.entry::<JointCommand>(&ENTRY).ok()?;
    Some((board, reader, entry))
}
