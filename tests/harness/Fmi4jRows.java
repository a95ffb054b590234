import java.io.File;
import java.util.ArrayList;
import java.util.List;
import no.ntnu.ihb.fmi4j.importer.fmi2.Fmu;
import no.ntnu.ihb.fmi4j.importer.fmi2.CoSimulationSlave;
import no.ntnu.ihb.fmi4j.modeldescription.variables.RealVariable;
import no.ntnu.ihb.fmi4j.modeldescription.variables.Causality;

/** tests/test_hosts.py's fixed run in FMI4j, every row: set NAME=VALUE before initialisation,
 *  then print "names" and one "row t y..." line after initialisation and after each of the N
 *  steps doStep((i) h, h), every Real output at %.17g (a double printed exactly). */
public class Fmi4jRows {
    public static void main(String[] args) throws Exception {
        if (args.length < 3) { System.err.println("usage: Fmi4jRows file.fmu N_STEPS STEP [NAME=VALUE ...]"); System.exit(2); }
        int n = Integer.parseInt(args[1]);
        double h = Double.parseDouble(args[2]);
        Fmu fmu = Fmu.from(new File(args[0]));
        CoSimulationSlave slave = fmu.asCoSimulationFmu().newInstance();
        if (!slave.setupExperiment(0.0, n * h, 0.0)) fail("setupExperiment");
        for (int i = 3; i < args.length; i++) {
            String[] kv = args[i].split("=", 2);
            long vr = slave.getModelVariables().getValueReference(kv[0]);
            slave.writeReal(new long[]{vr}, new double[]{Double.parseDouble(kv[1])});
        }
        if (!slave.enterInitializationMode()) fail("enterInitializationMode");
        if (!slave.exitInitializationMode()) fail("exitInitializationMode");
        List<RealVariable> outs = new ArrayList<>();
        StringBuilder names = new StringBuilder("names");
        for (RealVariable v : slave.getModelVariables().getReals()) {
            if (v.getCausality() != Causality.OUTPUT) continue;
            outs.add(v);
            names.append(' ').append(v.getName());
        }
        long[] vrs = new long[outs.size()];
        for (int j = 0; j < vrs.length; j++) vrs[j] = outs.get(j).getValueReference();
        System.out.println(names);
        double[] val = new double[vrs.length];
        double t = 0.0;
        for (int i = 0; i <= n; i++) {
            if (i > 0) {
                if (!slave.doStep(t, h)) fail("doStep at t=" + t);
                t = i * h;
            }
            slave.readReal(vrs, val);
            StringBuilder row = new StringBuilder("row ").append(String.format("%.17g", t));
            for (double x : val) row.append(' ').append(String.format("%.17g", x));
            System.out.println(row);
        }
        slave.terminate();
        slave.close();
        fmu.close();
        System.out.println("FMI4J ROWS OK");
    }
    static void fail(String what) {
        System.out.println("FMI4J FAIL: " + what + " returned false");
        System.exit(1);
    }
}
