"""The C++ side of the ns-3 channel (testbed/comms/ns3_channel.py), compiled at run time by
cppyy. The ns-3 Python bindings cannot connect Python functions to trace sources, so the
scenario is built in C++ and every frame's fate is recorded in a vector that Python reads.

One tb::Bridge holds one team: a node per robot with an 802.11 ad-hoc QoS device, a UDP socket
on the broadcast port, and the trace sources that tell each frame's fate, by packet uid."""

SOURCE = r"""
using namespace ns3;

namespace tb
{

// What happened to a frame, by packet uid. kind: an EventKind.
struct Event
{
    int kind;
    int node;
    uint64_t uid;
    int reason;
    int64_t ns;  // simulation time [ns]
};

enum EventKind
{
    TX_END = 0,      // the sender finished putting the frame on the air
    RX_DELIVERED,    // the frame reached the receiver's UDP socket
    RX_PHY_DROP,     // the receiver's PHY dropped it (reason: WifiPhyRxfailureReason)
    RX_ERROR,        // the receiver's PHY decoded it with errors (SINR too low, collision)
    MAC_DROP,        // the sender's MAC dropped it (reason: WifiMacDropReason)
    PHY_TX_DROP      // the sender's PHY could not transmit it
};

class Bridge
{
  public:
    std::vector<Event> events;
    // ns-3's own per-node counts, from the MAC's MacTx / MacRx traces (independent of the
    // socket and PHY traces above): frames handed to the MAC, frames and bytes it passed up
    std::vector<uint64_t> macTx, macRxFrames, macRxBytes;

    void Build(uint32_t n,
               const std::string& standard,
               const std::string& mode,
               double txDbm,
               const std::string& propagation,
               double exponent,
               double pl0Db,
               double maxDelayS,
               uint32_t seed,
               uint32_t run,
               bool obstacles)
    {
        RngSeedManager::SetSeed(seed);
        RngSeedManager::SetRun(run);
        m_nodes.Create(n);

        WifiHelper wifi;
        if (standard == "802.11b")
            wifi.SetStandard(WIFI_STANDARD_80211b);
        else if (standard == "802.11g")
            wifi.SetStandard(WIFI_STANDARD_80211g);
        else
            wifi.SetStandard(WIFI_STANDARD_80211a);
        // broadcast frames go at NonUnicastMode: every frame at the configured rate
        wifi.SetRemoteStationManager("ns3::ConstantRateWifiManager",
                                     "DataMode", StringValue(mode),
                                     "ControlMode", StringValue(mode),
                                     "NonUnicastMode", StringValue(mode));

        YansWifiChannelHelper channel;
        channel.SetPropagationDelay("ns3::ConstantSpeedPropagationDelayModel");
        if (propagation == "friis")
            channel.AddPropagationLoss("ns3::FriisPropagationLossModel");
        else
            channel.AddPropagationLoss("ns3::LogDistancePropagationLossModel",
                                       "Exponent", DoubleValue(exponent),
                                       "ReferenceDistance", DoubleValue(1.0),
                                       "ReferenceLoss", DoubleValue(pl0Db));
        Ptr<YansWifiChannel> ch = channel.Create();
        if (obstacles)
        {
            // the same loss model, then a per-pair extra loss (SetObstacleLoss): chained, the
            // losses add up in dB. The matrix model draws nothing random: streams unchanged
            Ptr<PropagationLossModel> first;
            if (propagation == "friis")
                first = CreateObject<FriisPropagationLossModel>();
            else
                first = CreateObjectWithAttributes<LogDistancePropagationLossModel>(
                    "Exponent", DoubleValue(exponent),
                    "ReferenceDistance", DoubleValue(1.0),
                    "ReferenceLoss", DoubleValue(pl0Db));
            m_obstacles = CreateObjectWithAttributes<MatrixPropagationLossModel>("DefaultLoss", DoubleValue(0.0));
            first->SetNext(m_obstacles);
            ch->SetPropagationLossModel(first);
            m_loss_probe = first;
        }
        YansWifiPhyHelper phy;
        phy.SetChannel(ch);
        phy.Set("TxPowerStart", DoubleValue(txDbm));
        phy.Set("TxPowerEnd", DoubleValue(txDbm));

        WifiMacHelper mac;
        mac.SetType("ns3::AdhocWifiMac", "QosSupported", BooleanValue(true));
        Config::SetDefault("ns3::WifiMacQueue::MaxDelay", TimeValue(Seconds(maxDelayS)));
        m_devices = wifi.Install(phy, mac, m_nodes);

        MobilityHelper mobility;
        mobility.SetMobilityModel("ns3::ConstantPositionMobilityModel");
        mobility.Install(m_nodes);

        InternetStackHelper stack;
        stack.Install(m_nodes);
        Ipv4AddressHelper address;
        address.SetBase("10.1.0.0", "255.255.0.0");
        address.Assign(m_devices);

        // fixed random streams: the same seed gives the same run, whatever ran before
        int64_t stream = 0;
        stream += wifi.AssignStreams(m_devices, stream);
        stream += channel.AssignStreams(ch, stream);
        stack.AssignStreams(m_nodes, stream);

        macTx.assign(n, 0);
        macRxFrames.assign(n, 0);
        macRxBytes.assign(n, 0);
        for (uint32_t i = 0; i < n; ++i)
        {
            Hook(i, DynamicCast<WifiNetDevice>(m_devices.Get(i)));
            Ptr<Socket> s = Socket::CreateSocket(m_nodes.Get(i), UdpSocketFactory::GetTypeId());
            s->SetAllowBroadcast(true);
            s->Bind(InetSocketAddress(Ipv4Address::GetAny(), kPort));
            s->Connect(InetSocketAddress(Ipv4Address::GetBroadcast(), kPort));
            s->SetRecvCallback(MakeBoundCallback(&Bridge::OnRecv, this, i));
            m_sockets.push_back(s);
        }
        // objects initialise when the simulation starts: play time 0 before the first send
        Simulator::Stop(Seconds(0));
        Simulator::Run();
    }

    void Place(uint32_t i, double x, double y, double z)
    {
        m_nodes.Get(i)->GetObject<MobilityModel>()->SetPosition(Vector(x, y, z));
    }

    Vector Position(uint32_t i) const
    {
        return m_nodes.Get(i)->GetObject<MobilityModel>()->GetPosition();
    }

    // The extra loss [dB] between nodes i and j, both ways (Build with obstacles).
    void SetObstacleLoss(uint32_t i, uint32_t j, double db)
    {
        m_obstacles->SetLoss(m_nodes.Get(i)->GetObject<MobilityModel>(),
                             m_nodes.Get(j)->GetObject<MobilityModel>(), db, true);
    }

    // What node j receives of node i's transmission [dBm], by the channel's loss models
    // (Build with obstacles; NaN without).
    double RxPowerDbm(uint32_t i, uint32_t j, double txDbm) const
    {
        if (!m_loss_probe)
            return std::nan("");
        return m_loss_probe->CalcRxPower(txDbm, m_nodes.Get(i)->GetObject<MobilityModel>(),
                                         m_nodes.Get(j)->GetObject<MobilityModel>());
    }

    // Hand one packet to node i's socket after delayNs, at user priority prio (its EDCA
    // access category). Returns the packet's uid, which every trace below reports.
    uint64_t Send(uint32_t i, const std::string& data, uint8_t prio, int64_t delayNs)
    {
        Ptr<Packet> p = Create<Packet>(reinterpret_cast<const uint8_t*>(data.data()), data.size());
        Simulator::Schedule(NanoSeconds(delayNs), &Bridge::DoSend, this, i, p, prio);
        return p->GetUid();
    }

    // Run the simulation up to time t [ns] from its start.
    void RunUntil(int64_t ns)
    {
        Simulator::Stop(NanoSeconds(ns) - Simulator::Now());
        Simulator::Run();
    }

    int64_t Now() const
    {
        return Simulator::Now().GetNanoSeconds();
    }

    uint32_t QueuedFrames(uint32_t i, uint8_t ac) const
    {
        Ptr<WifiMac> m = DynamicCast<WifiNetDevice>(m_devices.Get(i))->GetMac();
        return m->GetTxopQueue(AcIndex(ac))->GetNPackets();
    }

    void Clear()
    {
        events.clear();
    }

  private:
    static constexpr uint16_t kPort = 9000;
    NodeContainer m_nodes;
    Ptr<MatrixPropagationLossModel> m_obstacles;
    Ptr<PropagationLossModel> m_loss_probe;
    NetDeviceContainer m_devices;
    std::vector<Ptr<Socket>> m_sockets;

    void DoSend(uint32_t i, Ptr<Packet> p, uint8_t prio)
    {
        // WifiNetDevice picks the access category from the IP DS field (user priority = its
        // three top bits), replacing any socket priority tag: so the priority goes as TOS
        m_sockets[i]->SetIpTos(prio << 5);
        m_sockets[i]->Send(p);
    }

    void Add(int kind, uint32_t node, uint64_t uid, int reason)
    {
        events.push_back({kind, static_cast<int>(node), uid, reason, Simulator::Now().GetNanoSeconds()});
    }

    void Hook(uint32_t i, Ptr<WifiNetDevice> dev)
    {
        Ptr<WifiPhy> phy = dev->GetPhy();
        phy->TraceConnectWithoutContext("PhyTxEnd", MakeBoundCallback(&Bridge::OnTxEnd, this, i));
        phy->TraceConnectWithoutContext("PhyTxDrop", MakeBoundCallback(&Bridge::OnTxDrop, this, i));
        phy->TraceConnectWithoutContext("PhyRxDrop", MakeBoundCallback(&Bridge::OnRxDrop, this, i));
        phy->GetState()->TraceConnectWithoutContext("RxError", MakeBoundCallback(&Bridge::OnRxError, this, i));
        dev->GetMac()->TraceConnectWithoutContext("DroppedMpdu", MakeBoundCallback(&Bridge::OnMacDrop, this, i));
        dev->GetMac()->TraceConnectWithoutContext("MacTx", MakeBoundCallback(&Bridge::OnMacTx, this, i));
        dev->GetMac()->TraceConnectWithoutContext("MacRx", MakeBoundCallback(&Bridge::OnMacRx, this, i));
    }

    static void OnMacTx(Bridge* b, uint32_t i, Ptr<const Packet> p)
    {
        b->macTx[i] += 1;
    }

    static void OnMacRx(Bridge* b, uint32_t i, Ptr<const Packet> p)
    {
        b->macRxFrames[i] += 1;
        b->macRxBytes[i] += p->GetSize();
    }

    static void OnTxEnd(Bridge* b, uint32_t i, Ptr<const Packet> p)
    {
        b->Add(TX_END, i, p->GetUid(), 0);
    }

    static void OnTxDrop(Bridge* b, uint32_t i, Ptr<const Packet> p)
    {
        b->Add(PHY_TX_DROP, i, p->GetUid(), 0);
    }

    static void OnRxDrop(Bridge* b, uint32_t i, Ptr<const Packet> p, WifiPhyRxfailureReason why)
    {
        b->Add(RX_PHY_DROP, i, p->GetUid(), static_cast<int>(why));
    }

    static void OnRxError(Bridge* b, uint32_t i, Ptr<const Packet> p, double snr)
    {
        b->Add(RX_ERROR, i, p->GetUid(), 0);
    }

    static void OnMacDrop(Bridge* b, uint32_t i, WifiMacDropReason why, Ptr<const WifiMpdu> mpdu)
    {
        b->Add(MAC_DROP, i, mpdu->GetPacket()->GetUid(), static_cast<int>(why));
    }

    static void OnRecv(Bridge* b, uint32_t i, Ptr<Socket> s)
    {
        Address from;
        while (Ptr<Packet> p = s->RecvFrom(from))
        {
            b->Add(RX_DELIVERED, i, p->GetUid(), static_cast<int>(p->GetSize()));
        }
    }
};

// ns-3's own name of a PHY receive failure reason (e.g. PREAMBLE_DETECT_FAILURE).
std::string RxReasonName(int why)
{
    std::ostringstream out;
    out << static_cast<WifiPhyRxfailureReason>(why);
    return out.str();
}

// Frees every ns-3 object of the last team (the simulator is one per process).
void Reset()
{
    Simulator::Destroy();
}

} // namespace tb
"""

# Event kinds, as tb::EventKind numbers them
TX_END, RX_DELIVERED, RX_PHY_DROP, RX_ERROR, MAC_DROP, PHY_TX_DROP = range(6)
