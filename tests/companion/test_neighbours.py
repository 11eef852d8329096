"""The neighbour feed on real Zenoh sessions: graph neighbours heard directly, the others
from the ground's swarm picture, subscriptions following the plan."""

from __future__ import annotations

import time

from companion.neighbours import DIRECT_RING, NeighbourFeed
from companion.testing import make_plan
from gcs.picture import SwarmPicturePublisher
from protocol.keys import GCS, MissionKeys, uav_sender
from protocol.messages import UavState
from protocol.testing import LoopbackNet, free_port, wait_for
from protocol.transport import Qos
from protocol.zenoh_settings import ZenohMode, ZenohSettings

KEYS = MissionKeys("nbr")


def _state(uav: int, x: float, stamp: float | None = None) -> UavState:
    return UavState(uav_id=uav, position=(x, 0.0, 5.0), velocity=(0.0, 0.0, 0.0), yaw=0.0,
                    stamp=time.time() if stamp is None else stamp)


def test_graph_neighbours_directly_the_others_from_the_picture(net: LoopbackNet) -> None:
    net.listener(None, ZenohMode.ROUTER)
    ground = net.connector(GCS, ZenohMode.CLIENT)
    uavs = {u: net.connector(uav_sender(u), ZenohMode.CLIENT) for u in (1, 3, 4)}
    pubs = {u: t.publisher(KEYS.state(u), UavState, Qos.STREAM) for u, t in uavs.items()}
    # a chain 1 - 2 - 3 - 4: UAV 2's graph neighbours are 1 and 3
    chain = make_plan([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (6.0, 0.0, 0.0), (9.0, 0.0, 0.0)],
                      [1, 2, 3, 4], complete=False)
    me = net.connector(uav_sender(2), ZenohMode.CLIENT)
    feed = NeighbourFeed(me, 2)
    try:
        feed.follow(chain)
        assert feed.direct == {1, 3}
        assert pubs[1].wait_matched(5.0) and pubs[3].wait_matched(5.0)

        def heard(uavs_wanted: set[int]) -> bool:
            return uavs_wanted <= set(feed.states())

        def publish_all() -> None:
            for u in (1, 3, 4):
                pubs[u].put(_state(u, float(u)))

        wait_for(lambda: heard({1, 3}), 5.0, every=publish_all)
        time.sleep(0.3)  # what was still on its way lands before the count starts
        feed.states()
        before = dict(feed.intake)
        for _ in range(20):
            publish_all()
            time.sleep(0.005)
        wait_for(lambda: feed.states() and feed.intake["states"] >= before["states"] + 40, 5.0)
        time.sleep(0.1)
        feed.states()
        assert 4 not in feed.states()  # not a neighbour, and no picture yet
        assert feed.intake["states"] - before["states"] == 40  # 1's and 3's, never 4's
        assert feed.missed == 0

        # more of 1's states than its ring holds between two drains: the overflow is missed
        taken0 = feed.intake["states"]
        for i in range(150):
            pubs[1].put(_state(1, 100.0 + i))
        time.sleep(0.5)
        pubs[1].put(_state(1, 999.0))  # once: on loopback every put arrives (above)
        wait_for(lambda: feed.states()[1].position[0] == 999.0, 5.0)
        assert feed.missed >= 150 - DIRECT_RING
        assert feed.intake["states"] - taken0 + feed.missed == 151  # each one or the other

        # the ground's picture brings UAV 4 (and its own state is never taken from it)
        picture = SwarmPicturePublisher(ground, rate_hz=10.0)
        for u in (1, 2, 3, 4):
            picture.note(_state(u, 10.0 * u))
        wait_for(lambda: 4 in feed.states(), 5.0, every=lambda: picture.publish_due(time.time()))
        assert feed.states()[4].position[0] == 40.0
        assert feed.intake["pictures"] >= 1

        # a newer direct state wins over an older one in the picture, and vice versa
        old = time.time() - 1.0
        picture.note(_state(1, 99.0, stamp=old))
        pubs[1].put(_state(1, 7.0))
        wait_for(lambda: feed.states()[1].position[0] == 7.0, 5.0)
        picture._last = float("-inf")
        picture.publish_due(time.time())
        time.sleep(0.2)
        assert feed.states()[1].position[0] == 7.0

        # the plan changes: 4 becomes a neighbour, 1 is not any more
        ring = make_plan([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (6.0, 0.0, 0.0), (9.0, 0.0, 0.0)],
                         [1, 4, 2, 3], complete=False)  # chain 1 - 4 - 2 - 3
        feed.follow(ring)
        assert feed.direct == {3, 4}
        n0 = feed.intake["states"]
        wait_for(lambda: feed.states()[4].position[0] == 4.0, 5.0,
                 every=lambda: pubs[4].put(_state(4, 4.0)))
        assert feed.intake["states"] > n0
        feed.follow(None)
        assert feed.direct == frozenset()
        picture.close()
    finally:
        feed.close()


def test_states_and_the_picture_cross_two_linked_routers(net: LoopbackNet) -> None:
    """A fleet split over two machines: each with its router, the routers linked. A UAV on
    router B hears its graph neighbour on router A directly, and the ground's picture."""
    net.listener(None, ZenohMode.ROUTER)  # router A
    b_endpoint = f"tcp/127.0.0.1:{free_port()}"
    net.open(ZenohSettings(mode=ZenohMode.ROUTER, listen=(b_endpoint,),
                           connect=(net.endpoint,)), None)  # router B, linked to A
    on_b = ZenohSettings(mode=ZenohMode.CLIENT, connect=(b_endpoint,))
    ground = net.connector(GCS, ZenohMode.CLIENT)
    neighbour = net.connector(uav_sender(1), ZenohMode.CLIENT)
    me = net.open(on_b, uav_sender(2))
    pub = neighbour.publisher(KEYS.state(1), UavState, Qos.STREAM)
    chain = make_plan([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (6.0, 0.0, 0.0)], [1, 2, 3],
                      complete=False)
    feed = NeighbourFeed(me, 2)
    picture = SwarmPicturePublisher(ground, rate_hz=10.0)
    try:
        feed.follow(chain)
        wait_for(lambda: 1 in feed.states(), 10.0, every=lambda: pub.put(_state(1, 1.0)))
        picture.note(_state(3, 30.0))
        wait_for(lambda: 3 in feed.states(), 10.0,
                 every=lambda: picture.publish_due(time.time()))
        assert feed.states()[3].position[0] == 30.0
    finally:
        picture.close()
        feed.close()


def test_companions_of_one_process_decode_a_neighbours_state_once(net: LoopbackNet) -> None:
    """Two companions of one process (a fleet host) with a common graph neighbour: each
    takes its states in through its own session and its own receive rules, and both hold
    the one decoded state (protocol.receive.SharedDecodes)."""
    net.listener(None, ZenohMode.ROUTER)
    three = net.connector(uav_sender(3), ZenohMode.CLIENT)
    pub = three.publisher(KEYS.state(3), UavState, Qos.STREAM)
    chain = make_plan([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (6.0, 0.0, 0.0)], [2, 3, 4],
                      complete=False)  # 2 - 3 - 4
    feeds = [NeighbourFeed(net.connector(uav_sender(u), ZenohMode.CLIENT), u) for u in (2, 4)]
    try:
        for feed in feeds:
            feed.follow(chain)
        wait_for(lambda: all(3 in f.states() for f in feeds), 5.0,
                 every=lambda: pub.put(_state(3, 1.0)))
        time.sleep(0.2)  # what was still on its way lands
        for f in feeds:
            f.states()
        last = _state(3, 5.0)
        pub.put(last)
        wait_for(lambda: all(f.states()[3].position[0] == 5.0 for f in feeds), 5.0)
        a, b = (f.states()[3] for f in feeds)
        assert a == last and b is a
        assert all(f.intake["states"] >= 2 for f in feeds)
    finally:
        for feed in feeds:
            feed.close()


def test_without_the_ground_the_uavs_make_their_picture_from_beacons(net: LoopbackNet) -> None:
    """Each UAV's beacon (put only while the ground is gone, by the daemon) at beacon_hz,
    rate-limited on the states' stamps; every other UAV takes it in (not a graph
    neighbour either); a UAV ignores its own."""
    net.listener(None, ZenohMode.ROUTER)
    chain = make_plan([(0.0, 0.0, 0.0), (3.0, 0.0, 0.0), (6.0, 0.0, 0.0)], [2, 3, 4],
                      complete=False)
    me = NeighbourFeed(net.connector(uav_sender(2), ZenohMode.CLIENT), 2, beacon_hz=10.0)
    far = NeighbourFeed(net.connector(uav_sender(4), ZenohMode.CLIENT), 4, beacon_hz=10.0)
    quiet = NeighbourFeed(net.connector(uav_sender(5), ZenohMode.CLIENT), 5, beacon_hz=0.0)
    try:
        me.follow(chain)
        far.follow(chain)
        assert me.direct == {3} and 4 not in me.states()
        wait_for(lambda: 4 in me.states(), 5.0,
                 every=lambda: far.beacon_due(_state(4, 6.0, time.time())))
        time.sleep(0.3)
        me.states()
        before = me.intake["beacons"]
        t1 = time.time() + 0.5  # past the last beacon's period
        for k in range(50):  # one second of 50 Hz states: ten beacons
            far.beacon_due(_state(4, 7.0, t1 + 0.02 * k))
        wait_for(lambda: me.intake["beacons"] - before >= 10, 5.0, every=me.states)
        time.sleep(0.3)
        me.states()
        assert me.intake["beacons"] - before == 10
        assert me.states()[4].position[0] == 7.0
        assert 4 not in far.states()  # its own beacon is not another UAV
        assert me.missed == 0 and not me.dropped()
        for k in range(20):  # beacon_hz = 0: none
            quiet.beacon_due(_state(5, 9.0, time.time() + 0.2 * k))
        time.sleep(0.3)
        assert 5 not in me.states()
    finally:
        me.close()
        far.close()
        quiet.close()
